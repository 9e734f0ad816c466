"""The judge app's routes, one router per audience.

* :mod:`~dmirl.judge.routes.participant` -- the pages a judge opens: the
  invitation link, the judge page, the image and the static files;
* :mod:`~dmirl.judge.routes.api` -- the judge page's JSON API (next task, consent,
  score, can't judge, undo);
* :mod:`~dmirl.judge.routes.admin` -- the results page, its API and the export.
"""

from . import admin, api, participant

ROUTERS = (participant.router, api.router, admin.router)

__all__ = ["ROUTERS"]
