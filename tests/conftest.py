import sys
from pathlib import Path

# Make `strategies` importable from the tests.
sys.path.insert(0, str(Path(__file__).parent))
