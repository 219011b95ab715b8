"""Every pipeline by the name a config's `flow:` gives it."""
from __future__ import annotations

from twinframe.flows.pipelines.config import register_union_tags
from twinframe.flows.pipelines.feature import FEATURE
from twinframe.flows.pipelines.pointing import POINTING
from twinframe.flows.pipelines.slots import all_kinds

FLOWS = {"feature": FEATURE, "pointing": POINTING}
register_union_tags(all_kinds())
