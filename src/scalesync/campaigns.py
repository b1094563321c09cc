"""Scale-free verification campaigns: ``sweep``, ``report`` and the campaign result.

Needs the ``sweep`` extra (``pip install 'scalesync[sweep]'``). See ``docs/campaigns.md``.
"""

from ._campaign import (
    BUILTIN,
    FAMILIES,
    Campaign,
    CampaignSpec,
    RunTask,
    campaign_for,
    load_campaign,
    open_campaign,
    report,
    sweep,
)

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
