"""Pure codecs and streaming parsers for the OptoForce / OnRobot HEX F/T sensor.

No I/O happens here; see :mod:`semiactive.worlds.optoforce.driver` for the drivers. The
implementations live in :mod:`.common`, :mod:`.usb_codec` and :mod:`.rdt_codec`; this module
gathers their public names.

Two transports (see ``docs/sensor.md`` and ``docs/interfaces.md``):

* USB DAQ (CDC serial, 1 Mbaud): 22-byte big-endian data frames with header
  ``AA 07 08 10``, uint16 sample counter, uint16 status, six int16 counts and a uint16
  checksum (sum of bytes 0-19).  Host-to-DAQ configuration command of 9 bytes, a 7-byte
  configuration reply, and a serial-number query/reply.
* Ethernet DAQ / Compute Box: ATI Net F/T style "RDT" over UDP port 49152, 8-byte
  ``!HHI`` requests and 36-byte ``!IIIiiiiii`` records (force = value / 10000 N,
  torque = value / 100000 N m).

All wrenches are ``(Fx, Fy, Fz, Tx, Ty, Tz)`` in the sensor frame, N and N m.
"""

from __future__ import annotations

from semiactive.worlds.optoforce.common import (
    FILTER_CUTOFF_HZ,
    MAX_SPEED,
    OVERLOAD_STATUS,
    TARE,
    UNTARE,
    ForceSample,
    checksum16,
    overload_axes,
    overload_bit,
    rate_to_speed,
    speed_to_rate,
    validate_sensitivities,
)
from semiactive.worlds.optoforce.rdt_codec import (
    RDT_CMD_BIAS,
    RDT_CMD_SET_FILTER,
    RDT_CMD_SET_SPEED,
    RDT_CMD_START,
    RDT_CMD_STOP,
    RDT_FORCE_SCALE,
    RDT_HEADER,
    RDT_PORT,
    RDT_RECORD_LEN,
    RDT_REQUEST_LEN,
    RDT_TORQUE_SCALE,
    RdtRecord,
    RdtSequenceTracker,
    decode_rdt_record,
    decode_rdt_records,
    decode_rdt_request,
    encode_rdt_record,
    encode_rdt_request,
    wrench_to_rdt_values,
)
from semiactive.worlds.optoforce.usb_codec import (
    BAUDRATE,
    CONFIG_HEADER,
    CONFIG_LEN,
    CONFIG_REPLY_HEADER,
    CONFIG_REPLY_LEN,
    DATA_HEADER,
    FRAME_LEN,
    SERIAL_QUERY,
    SERIAL_REPLY_HEADER,
    UsbConfig,
    UsbFrame,
    UsbFrameParser,
    decode_config_command,
    decode_usb_frame,
    encode_config_command,
    encode_config_reply,
    encode_serial_query,
    encode_serial_reply,
    encode_usb_frame,
    inner_header_offset,
    wrench_to_counts,
)

__all__ = [
    "BAUDRATE",
    "CONFIG_HEADER",
    "CONFIG_LEN",
    "CONFIG_REPLY_HEADER",
    "CONFIG_REPLY_LEN",
    "DATA_HEADER",
    "FILTER_CUTOFF_HZ",
    "FRAME_LEN",
    "MAX_SPEED",
    "OVERLOAD_STATUS",
    "RDT_CMD_BIAS",
    "RDT_CMD_SET_FILTER",
    "RDT_CMD_SET_SPEED",
    "RDT_CMD_START",
    "RDT_CMD_STOP",
    "RDT_FORCE_SCALE",
    "RDT_HEADER",
    "RDT_PORT",
    "RDT_RECORD_LEN",
    "RDT_REQUEST_LEN",
    "RDT_TORQUE_SCALE",
    "SERIAL_QUERY",
    "SERIAL_REPLY_HEADER",
    "TARE",
    "UNTARE",
    "ForceSample",
    "RdtRecord",
    "RdtSequenceTracker",
    "UsbConfig",
    "UsbFrame",
    "UsbFrameParser",
    "checksum16",
    "decode_config_command",
    "decode_rdt_record",
    "decode_rdt_records",
    "decode_rdt_request",
    "decode_usb_frame",
    "encode_config_command",
    "encode_config_reply",
    "encode_rdt_record",
    "encode_rdt_request",
    "encode_serial_query",
    "encode_serial_reply",
    "encode_usb_frame",
    "inner_header_offset",
    "overload_axes",
    "overload_bit",
    "rate_to_speed",
    "speed_to_rate",
    "validate_sensitivities",
    "wrench_to_counts",
    "wrench_to_rdt_values",
]
