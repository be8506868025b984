"""HIL campaigns: a sequence of compensated star fields or Moon scenes fed to the camera under test,
each frame saved with its truth and measured (paper section 6)."""

from retina_gui.core.hil.campaign.directory import read_log
from retina_gui.core.hil.campaign.run import CampaignSummary, run_campaign
from retina_gui.core.hil.campaign.spec import (
    CampaignSpec,
    MoonSettings,
    StarSettings,
    campaign_spec_from_dict,
    load_campaign_spec,
)

__all__ = [
    "CampaignSpec",
    "CampaignSummary",
    "MoonSettings",
    "StarSettings",
    "campaign_spec_from_dict",
    "load_campaign_spec",
    "read_log",
    "run_campaign",
]
