# Summary of the dependency graph of (current, goal). Edge i -> j: the goal footprint of i
# overlaps the current footprint of j, so j must move before i can be placed.

# Objects already at their goal.
uint32[] done
# Objects with no outgoing edge (can be placed now).
uint32[] independent
# Acyclic objects that depend on others, grouped per chain, listed from the free end.
IdGroup[] chains
# Strongly connected components of size >= 2.
IdGroup[] cycles
# Edges as parallel arrays: edge k is edge_from[k] -> edge_to[k].
uint32[] edge_from
uint32[] edge_to
