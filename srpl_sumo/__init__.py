"""srpl-sumo: a SUMO-backed benchmark for safe RL in driving, with Steps-to-Cost (SRPL) representations.

Data flow, one subpackage per stage:
scenario (data model, readers, synthetic) -> net (SUMO network, routes, drivable area, cache)
-> sim (libsumo session, ego, traffic, sensors) -> env (Gymnasium env, wrappers)
-> algos (on-policy core + five safe-RL learners) and srpl (Steps-to-Cost)
-> evaluation (metrics, Wilcoxon, robustness) -> report (tables, plots).
"""

__version__ = "0.1.0"

try:  # registration must not make `import srpl_sumo` fail while the env stage is absent
    from .env.registration import register_envs as _register_envs
except ImportError:  # pragma: no cover
    _register_envs = None
if _register_envs is not None:
    _register_envs()
