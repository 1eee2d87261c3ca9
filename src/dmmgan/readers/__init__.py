"""Readers of the motion formats that users have, each to the flat in-memory archive of
:mod:`dmmgan.data`: ``{"Subject/Action trial": (T, J, 3)}`` in metres, z up, with the source's
frame rate."""
