import sys
from pathlib import Path

# The numpy references live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))
