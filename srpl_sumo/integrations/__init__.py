"""Bridges from this project's environments to other RL libraries (imported on demand, never by the stages).

`srpl_sumo.integrations.omnisafe` registers the driving env (and the toy env) as OmniSafe 0.5.0 CMDPs;
it needs OmniSafe installed (Python 3.10, numpy < 2: benchmarks/peers/omnisafe_peer/setup.sh).
"""
