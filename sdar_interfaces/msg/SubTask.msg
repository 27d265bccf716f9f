# One candidate dual-arm sub-task (a pair (i, j) of the paper): one ArmTask per arm.

uint8 KIND_SINGLE=0       # one object left: one arm acts, the other retracts
uint8 KIND_INDEPENDENT=1  # two independent objects
uint8 KIND_CHAIN=2        # the terminal pair of a chain (or a chain end + an independent object)
uint8 KIND_SWAP=3         # a 2-cycle: both arms pick, then place crosswise, no buffer
uint8 KIND_CYCLE=4        # adjacent pair of a longer cycle; one object goes to a buffer
uint8 KIND_PLACE=5        # both arms already hold their objects: place them

uint8 kind
ArmTask left
ArmTask right
