"""Obstacle maps: occupancy grids, map files, procedural maps, planning on a map's own grid."""
