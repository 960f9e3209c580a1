"""crnsim: node selection in communication-limited cognitive radar networks.

A fast, faithful simulator of the network of Howard, Thornton and Buehrer, "Timely Target
Tracking in Cognitive Radar Networks": M radar nodes track targets with Kalman filters and a
fusion center hears only C of them per update period, chosen by a selection policy.

>>> import crnsim
>>> result = crnsim.simulate(crnsim.Scenario(capacity=5), policy="aoi", seed=1)
>>> {"mean_gospa", "mean_error", "frac_under_5m", "mean_missed"} <= set(result.summary())
True
"""

# First: in the crnsim command, a Ctrl-C during the imports is one line and exit status 130.
import crnsim.interrupts  # noqa: F401  (isort: skip)
from importlib.metadata import PackageNotFoundError, version

try:  # one source of the version: the package metadata (pyproject.toml)
    __version__ = version("crnsim")
except PackageNotFoundError:  # pragma: no cover - run from a source tree, not installed
    __version__ = "0+unknown"

from crnsim.errors import ConfigError, PolicyError
from crnsim.scenario import Scenario
from crnsim.simulation import RunResult, simulate

# With crnsim[rl], gymnasium.make("crnsim/NodeSelection-v0") works after `import crnsim`: only
# an entry-point string is registered; an optional extra never breaks this import.
try:
    from crnsim.envs import register_env as _register_env

    _register_env()
except Exception as _exc:  # pragma: no cover - a broken gymnasium install
    import warnings as _warnings

    _warnings.warn(f"crnsim: Gymnasium environment not registered: {_exc}", stacklevel=2)

__all__ = ["ConfigError", "PolicyError", "RunResult", "Scenario", "__version__", "simulate"]
