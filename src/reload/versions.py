"""The simulator's version numbers: what a return means and which numerics compute it.

They live here, below every layer, so that provenance and the checkpoint format can
record them without importing the simulator (and JAX); ``reload.sim.core``
re-exports both.
"""

#: Version of the simulator's semantics (what a return means). 1: reload 0.1
#: (turn, then drive; a target under the robot in view at any heading).
#: 2: reload 0.2, the original's (drive, then turn; a target under the robot
#: never in view). Checkpoints record it; a policy trained on other semantics
#: is refused (see CHANGELOG.md).
SEMANTICS_VERSION = 2

#: Version of the simulator's numerics (which random stream and float code compute
#: a result; docs/reliability.md). 1: reload up to 0.2 (threefry, N + 1 uniforms
#: per target, the (T, N) probability vectors' entropy). 2: a counter-hash stream,
#: the N - 1 class shares at 16 bits, the formula detector's entropy from its shares
#: in a batch-minor layout under ``vmap`` (docs/speed.md). The semantics are the
#: same: the same distributions, other bits. Checkpoints, result files and reports
#: record it; a checkpoint of numerics 1 still loads.
NUMERICS_VERSION = 2
