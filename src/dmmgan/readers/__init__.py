"""Readers of the motion formats that users have, each to the flat in-memory archive of
:mod:`dmmgan.data`: ``{"Subject/Action trial": (T, J, 3)}`` in metres, z up, with the source's
frame rate.

- :mod:`dmmgan.readers.bvh`: BVH motion capture (forward kinematics, units, up axis).
- :mod:`dmmgan.readers.joint_maps`: a source's named joints -> the skeleton's (built-in maps,
  TOML maps, and the rules for the joints a source lacks), for any reader.
"""
