"""Put on PYTHONPATH by the batch tests only: every Python process they start knows the toybatch flow."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
try:
    from tests.flows.toybatch import register
    register()
except ImportError:          # a process without twinframe installed (none of the tests start one)
    pass
