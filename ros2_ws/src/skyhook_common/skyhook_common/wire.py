"""The rig's per-step messages in their serialized form (CDR), without message objects.

Building, serializing and deserializing sensor_msgs/JointState objects costs more Python
time per step than the plant's physics or the controller's law, so the nodes read and
write their per-step messages as bytes. A `JointStateWire` is made once from a template
that rclpy's own serializer produced (with marker values in every slot), so it knows
where the stamp and the values sit:

- `encode(stamp_ns, *values)` gives the serialized message with those values;
- `parse(raw)` gives (stamp_ns, *values) for a message in exactly the template's layout
  (same names, same array lengths, empty frame_id, little-endian) and None for anything
  else, which the node then deserializes and checks the ordinary way, so no message is
  misread and none is rejected for its layout alone.

No rclpy import: the templates come from the node.
"""

from __future__ import annotations

import struct

CDR_LE = b'\x00\x01'
_STAMP = struct.Struct('<iI')
STAMP_OFFSET = 4                 # after the 4-byte encapsulation header: header.stamp.sec, .nanosec


def marker(slot: int) -> float:
    """The distinct value template slot `slot` holds (exact in binary, unlikely in data)."""
    return 1234.5 + 0.25 * slot


JOINT_STATE_ARRAYS = ('position', 'velocity', 'effort')


def joint_state_layout(names, counts: dict):
    """Byte ranges of a serialized sensor_msgs/JointState with an empty frame_id (XCDR1, LE).

    Args:
        names: the joint names.
        counts: number of values per array field ('position', 'velocity', 'effort'; missing = 0).
    Returns:
        (size, padding, values): total size in bytes, the alignment padding ranges (their
        bytes are unspecified: serializers leave whatever was in memory), and
        {field: offset of its first double}.
    """
    pos = 4                                   # after the encapsulation header; alignment counts from here
    padding = []

    def align(n):
        nonlocal pos
        pad = (-(pos - 4)) % n
        if pad:
            padding.append((pos, pos + pad))
        pos += pad

    pos += 8                                  # header.stamp (int32 sec, uint32 nanosec)
    align(4)
    pos += 4 + 1                              # frame_id: length 1, NUL
    align(4)
    pos += 4                                  # name: count
    for name in names:
        align(4)
        pos += 4 + len(name.encode()) + 1
    values = {}
    for field in JOINT_STATE_ARRAYS:
        align(4)
        pos += 4                              # count
        count = counts.get(field, 0)
        if count:
            align(8)
            values[field] = pos
            pos += 8 * count
    return pos, padding, values


class JointStateWire:
    """Encoder and parser of one canonical JointState layout.

    Args:
        template: serialized JointState (empty frame_id) whose value slots hold
            marker(0), marker(1), ... in the order of `fields`.
        names: its joint names.
        fields: the array fields that carry values, in slot order, e.g. ('position', 'velocity').
        counts: number of values in each of those fields (the other arrays are empty).
    Raises:
        ValueError: the template is not little-endian CDR or not laid out as computed.
    """

    def __init__(self, template: bytes, names, fields: tuple[str, ...], counts: tuple[int, ...]):
        if template[:2] != CDR_LE:
            raise ValueError(f'template is not little-endian CDR: {template[:4].hex()}')
        size, padding, offsets = joint_state_layout(names, dict(zip(fields, counts)))
        if not 0 <= len(template) - size <= 8:
            raise ValueError(f'template has {len(template)} bytes, the layout {size}')
        # serialize_message may append up to 8 bytes of tail padding; what a publisher puts
        # on the wire ends with the last field, and strict readers (rosbags) insist on that.
        template = template[:size]
        self.names = tuple(names)
        self.fields = fields
        self.counts = counts
        self.size = size
        self._buffer = bytearray(template)
        for lo, hi in padding:
            self._buffer[lo:hi] = bytes(hi - lo)
        self._blocks = []            # (offset, struct, count) of each field's contiguous doubles
        variable = [(STAMP_OFFSET, STAMP_OFFSET + 8)] + padding
        slot = 0
        for field, count in zip(fields, counts):
            offset = offsets[field]
            block = struct.Struct(f'<{count}d')
            if block.unpack_from(template, offset) != tuple(marker(slot + i) for i in range(count)):
                raise ValueError(f'template has no markers {marker(slot)}... at {field}')
            self._blocks.append((offset, block, count))
            variable.append((offset, offset + block.size))
            slot += count
        self._constant = []          # byte ranges that must equal the template's
        start = 0
        for lo, hi in sorted(variable):
            if lo > start:
                self._constant.append((start, lo, bytes(template[start:lo])))
            start = max(start, hi)
        if start < self.size:
            self._constant.append((start, self.size, bytes(template[start:])))

    def encode(self, stamp_ns: int, *values: float) -> bytes:
        """The serialized message stamped stamp_ns carrying `values` (slot order)."""
        buffer = self._buffer
        _STAMP.pack_into(buffer, STAMP_OFFSET, *divmod(stamp_ns, 1_000_000_000))
        i = 0
        for offset, block, count in self._blocks:
            block.pack_into(buffer, offset, *values[i:i + count])
            i += count
        return bytes(buffer)

    def parse(self, raw: bytes):
        """(stamp_ns, *values) of a message in the canonical layout, else None.

        Up to 8 bytes of tail padding after the last field are accepted.
        """
        if not 0 <= len(raw) - self.size <= 8:
            return None
        for lo, hi, expected in self._constant:
            if raw[lo:hi] != expected:
                return None
        sec, nanosec = _STAMP.unpack_from(raw, STAMP_OFFSET)
        values = [sec * 1_000_000_000 + nanosec]
        for offset, block, _count in self._blocks:
            values.extend(block.unpack_from(raw, offset))
        return tuple(values)


def joint_state_template(message_class, names, fields: tuple[str, ...], counts: tuple[int, ...], serialize):
    """A JointStateWire for `names` with `fields` of `counts` values, from rclpy's serializer.

    Args:
        message_class: sensor_msgs.msg.JointState.
        names: the joint names.
        fields, counts: see JointStateWire.
        serialize: rclpy.serialization.serialize_message.
    """
    msg = message_class(name=list(names))
    slot = 0
    for field, count in zip(fields, counts):
        setattr(msg, field, [marker(slot + i) for i in range(count)])
        slot += count
    return JointStateWire(serialize(msg), names, fields, counts)


class ClockWire:
    """Serialized rosgraph_msgs/Clock messages from one template."""

    def __init__(self, template: bytes):
        if template[:2] != CDR_LE or len(template) < STAMP_OFFSET + 8:
            raise ValueError(f'clock template is not little-endian CDR: {template[:4].hex()}')
        self._buffer = bytearray(template)

    def encode(self, stamp_ns: int) -> bytes:
        _STAMP.pack_into(self._buffer, STAMP_OFFSET, *divmod(stamp_ns, 1_000_000_000))
        return bytes(self._buffer)
