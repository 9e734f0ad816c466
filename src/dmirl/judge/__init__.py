"""The judge app: real people score trajectories in a browser (``pip install dmirl[judge]``).

A door onto the library (docs/judge.md): it stores a study and its scores
(:mod:`~dmirl.judge.storage`), hands out trajectories to judges
(:mod:`~dmirl.judge.assignment`), serves the judge and admin pages
(:mod:`~dmirl.judge.app`), and refits the reward as the scores come in
(:mod:`~dmirl.judge.results`, built on :mod:`~dmirl.judge.live`,
:mod:`~dmirl.judge.agreement` and :mod:`~dmirl.judge.calibration`). The web
stack (FastAPI, uvicorn, Jinja2, SQLAlchemy) is imported by the modules that
need it, never by ``import dmirl``.
"""
