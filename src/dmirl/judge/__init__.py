"""The judge app: real people score trajectories in a browser (``pip install dmirl[judge]``).

A door onto the library (docs/judge.md): it stores a study and its scores
(:mod:`~dmirl.judge.storage`, tables in :mod:`~dmirl.judge.schema`), hands out
trajectories to judges (:mod:`~dmirl.judge.assignment`), serves the judge and
admin pages (:mod:`~dmirl.judge.app`, routes in :mod:`~dmirl.judge.routes` with
the dependencies of :mod:`~dmirl.judge.deps`), and refits the reward as the
scores come in (:mod:`~dmirl.judge.results`, built on :mod:`~dmirl.judge.live`
and on :mod:`dmirl.ratings` for agreement and calibration). The web stack
(FastAPI, uvicorn, Jinja2, SQLAlchemy) is imported by the modules that need it,
never by ``import dmirl``.
"""
