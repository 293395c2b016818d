"""The action codes of `LeakDetection-v0` (SPEC.md section 1), the one place they are defined.

Module-level ints, so compiled kernels read them as constants.
"""

NORTH, SOUTH, EAST, WEST, SENSE, REPORT = 0, 1, 2, 3, 4, 5
N_ACTIONS = 6
ACTION_NAMES = ("north", "south", "east", "west", "sense", "report")
"""Names indexed by action code."""
MOVES = (NORTH, SOUTH, EAST, WEST)
