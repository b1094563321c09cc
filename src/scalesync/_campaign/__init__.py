"""Scale-free verification campaigns on Dask (needs ``pip install 'scalesync[sweep]'``)."""

from ._families import FAMILIES
from ._report import report
from ._spec import BUILTIN, CampaignSpec, RunTask, campaign_for, load_campaign
from ._sweep import Campaign, open_campaign, sweep

__all__ = [
    "BUILTIN",
    "FAMILIES",
    "Campaign",
    "CampaignSpec",
    "RunTask",
    "campaign_for",
    "load_campaign",
    "open_campaign",
    "report",
    "sweep",
]
