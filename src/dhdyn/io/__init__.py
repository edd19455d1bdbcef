"""Robot files in and out: the formats dhdyn reads a model from and writes a model to.

URDF: :mod:`dhdyn.io.urdf_read` parses the untrusted XML, :mod:`dhdyn.io.urdf_import`
builds the DH rows of a robot file from it, :mod:`dhdyn.io.urdf_write` writes a robot as URDF.
"""
