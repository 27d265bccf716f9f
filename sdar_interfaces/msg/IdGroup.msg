# An ordered group of object ids (a chain from its free end, or a cycle in edge order).
uint32[] ids
