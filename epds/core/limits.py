"""The bounds every command checks its sizes and readings against, each stated once.

A size a user types (drones, nodes, seconds) has an upper bound so that a slip of the finger
cannot start a run that never ends; a value read from a file (a battery voltage) has the range
a real Crazyflie can produce, so that garbage is refused instead of computed with. The README's
command table quotes these numbers.
"""

MAX_SEED = 2**32 - 1
"""Seeds are 32-bit, as numpy's generators take them."""
MAX_DRONES = 10_000
"""``epds simulate --drones``: 1,000 drones take about 2 s on two cores, 10,000 about 80 s."""
MAX_OPTIMUM_DRONES = 200
"""``epds optimum --drones``: the model grows with the square of the stays at a node; 10 drones
solve in about a second on cbd7."""
MAX_NODES = 1_000
"""``random:N`` networks (placing N nodes apart grows with N squared)."""
MAX_SEGMENT_S = 3_600.0
"""A segment's planned flight time (``epds predict --segment-s``): a charge lasts about 7 min."""
MAX_LOG_S = 7_200.0
"""The span of a logged flight to replay (``skysim replay-log``)."""
MAX_BENCH_DRONES = 500
"""``skysim bench --drones``."""
MAX_BENCH_S = 3_600.0
"""``skysim bench --seconds``."""
VBAT_RANGE_V = (2.5, 4.5)
"""A 1S LiPo reads within this range from empty under load to above full; a logged vbat outside
it is not a battery voltage."""
MAX_LOG_EXTENT_M = 1_000.0
"""How far a logged position may lie from the log's first (a Crazyflie's radio range is about
1 km); beyond it the position column is not metres."""
MAX_WIND_KMH = 100.0
"""A wind spec's speed (``N20``, ``const:vx,vy,vz``): storm force; a Crazyflie gives up near
20 km/h, and a faster wind is a typing slip, not a condition to fly in."""
