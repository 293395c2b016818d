"""studies: comparable studies across grids, sensor models, representations and agents.

``python -m studies run <preset>`` runs a preset (see `studies.presets`) into
``results/<study>/``; `studies.harness` runs jobs resumably on a local process pool or Ray,
`studies.summary` computes the statistics and `studies.figures` draws every figure.
"""
