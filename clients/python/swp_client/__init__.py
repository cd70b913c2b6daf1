"""Client of swpd, the Shallow Water Particles daemon.

- ``swp_client.pb`` / ``swp_client.rpc``: messages and the ``SimulationStub`` generated from
  ``proto/swp/v1/swp.proto`` at install time.
- ``swp_client.codec.decode_frame``: a ``HeightFrame`` (RAW_F32 or SWPZ) as a numpy array.
"""

from .swp.v1 import swp_pb2 as pb
from .swp.v1 import swp_pb2_grpc as rpc
from .codec import decode_frame, decode_swpz

__all__ = ["pb", "rpc", "decode_frame", "decode_swpz"]
