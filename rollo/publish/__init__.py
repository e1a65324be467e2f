"""The live estimate out to other programs: the datagram's schema (``schema``, pure) and the
UDP publisher and reader (``udp``, sockets). See docs/publish.md."""

from rollo.publish.schema import Estimate, EstimateDatagramError, EstimateStatus, decode, encode
from rollo.publish.udp import DEFAULT_PUBLISH_PORT, EstimatePublisher, EstimateReader, parse_publish_url

__all__ = [
    "DEFAULT_PUBLISH_PORT",
    "Estimate",
    "EstimateDatagramError",
    "EstimatePublisher",
    "EstimateReader",
    "EstimateStatus",
    "decode",
    "encode",
    "parse_publish_url",
]
