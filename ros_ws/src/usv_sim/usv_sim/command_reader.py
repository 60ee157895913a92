"""A topic reader that hands every sample over with the GID of the writer that sent it.

rclpy 7.1.6 (Jazzy) gives a subscription callback no publisher GID (its MessageInfo has only
the timestamps and sequence numbers), and the EventsExecutor cannot call a callback that
takes a MessageInfo at all. rcl's take does fill it in (``rmw_message_info_t``), so this
reader owns an rcl subscription that no executor waits on and takes from it through ctypes:

- rmw calls a callback on the DDS receive thread when samples arrive. That callback is libc's
  ``eventfd_write`` itself, with the reader's eventfd as its user data (rmw calls it as
  ``callback(user_data, count)``, which on the x86-64 and AArch64 calling conventions is
  ``eventfd_write(fd, count)``): no Python, so the DDS thread never waits for the GIL. A
  Python callback there would, once per sample, and a flood of one writer's samples would
  then hold up every other sample and discovery message of the process behind it;
- a waker thread blocks on the eventfd and schedules one drain task on the node's executor
  (at most one pending at a time; both executors take tasks from other threads);
- the drain takes up to ``BATCH`` samples serialized, with their message info, and passes
  each writer's GID (16 bytes, the same as ``endpoint_gid`` of
  ``Node.get_publishers_info_by_topic``) and the CDR bytes to the handler, which can refuse
  a sample before paying to deserialize it; with more waiting it schedules itself again, so
  the executor's other work runs between batches.
"""

import ctypes
import os
import threading

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.type_support import check_is_valid_msg_type

# rmw's RMW_GID_STORAGE_SIZE in Jazzy; RCL_RET_OK and RCL_RET_SUBSCRIPTION_TAKE_FAILED.
_GID_SIZE = 16
_RET_OK = 0
_RET_TAKE_FAILED = 401
_INITIAL_CAPACITY = 1024
# Samples taken per drain task: a flood is read in slices, other callbacks run between them.
BATCH = 200


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    # rcutils_uint8_array_t, which rmw_serialized_message_t is.
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * _GID_SIZE)]


class _MessageInfo(ctypes.Structure):
    # rmw_message_info_t of rmw 7.3 (Jazzy).
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64),
                ('publisher_gid', _Gid), ('from_intra_process', ctypes.c_bool)]


_EVENT_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_size_t)
_NO_CALLBACK = _EVENT_CALLBACK()
_libraries = None


def _load():
    """Return librcl, librcutils (as rclpy loaded them: RTLD_NOLOAD) and eventfd_write."""
    global _libraries
    if _libraries is None:
        libc = ctypes.CDLL(None)
        notify = ctypes.cast(libc.eventfd_write, _EVENT_CALLBACK)
        rcl = ctypes.CDLL('librcl.so', mode=os.RTLD_NOLOAD)
        rcutils = ctypes.CDLL('librcutils.so', mode=os.RTLD_NOLOAD)
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_SerializedMessage), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_SerializedMessage)]
        rcl.rcl_take_serialized_message.argtypes = [
            ctypes.c_void_p, ctypes.POINTER(_SerializedMessage),
            ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
        rcl.rcl_subscription_set_on_new_message_callback.argtypes = [
            ctypes.c_void_p, _EVENT_CALLBACK, ctypes.c_void_p]
        _libraries = rcl, rcutils, notify
    return _libraries


class WriterAwareReader:
    """Reads ``topic`` of ``msg_type``; ``handler(gid, data)`` for every sample taken."""

    def __init__(self, node, msg_type, topic, qos_profile, handler):
        self._rcl, self._rcutils, notify = _load()
        self._node = node
        self._handler = handler
        check_is_valid_msg_type(msg_type)
        with node.handle:
            self._subscription = _rclpy.Subscription(
                node.handle, msg_type, node.resolve_topic_name(topic),
                qos_profile.get_c_qos_profile())
        self._buffer = _SerializedMessage()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer),
                                                  _INITIAL_CAPACITY, ctypes.byref(allocator)):
            raise MemoryError(f'no buffer for the samples of {topic}')
        self._info = _MessageInfo()
        # Made once: a take per sample would otherwise build these ctypes objects each time.
        self._take_args = (ctypes.byref(self._buffer), ctypes.byref(self._info), None)
        self._gid = self._info.publisher_gid.data
        self._drain_pending = False
        self.topic = topic
        self._wakeup = os.eventfd(0, os.EFD_CLOEXEC)
        self._waker = threading.Thread(target=self._wait_for_samples, daemon=True,
                                       name=f'waker {topic}')
        self._waker.start()
        with self._subscription:
            self._rcl.rcl_subscription_set_on_new_message_callback(
                self._subscription.pointer, notify, ctypes.c_void_p(self._wakeup))

    def _wait_for_samples(self):
        while True:
            os.eventfd_read(self._wakeup)  # blocks without the GIL
            if self._subscription is None:
                return
            self._schedule()

    def _schedule(self):
        executor = self._node.executor
        if self._drain_pending or executor is None:
            return
        self._drain_pending = True
        try:
            executor.create_task(self._drain)
        except RuntimeError:
            # The executor is shutting down; nothing is read any more.
            self._drain_pending = False

    def _drain(self):
        self._drain_pending = False
        if self.take(BATCH) == BATCH:
            self._schedule()

    def matched_writers(self):
        """Return how many writers the reader is matched with (DDS matching, not the graph)."""
        with self._subscription:
            return self._subscription.get_publisher_count()

    def take(self, limit):
        """Take up to ``limit`` waiting samples, hand each to the handler; return the count."""
        taken = 0
        take = self._rcl.rcl_take_serialized_message
        buffer = self._buffer
        while self._subscription is not None and taken < limit:
            with self._subscription:
                ret = take(self._subscription.pointer, *self._take_args)
            if ret == _RET_TAKE_FAILED:
                break
            if ret != _RET_OK:
                self._node.get_logger().error(
                    f'taking a sample of {self.topic} failed (rcl error {ret})',
                    throttle_duration_sec=1.0)
                break
            taken += 1
            data = ctypes.string_at(buffer.buffer, buffer.buffer_length)
            self._handler(bytes(self._gid), data)
        return taken

    def destroy(self):
        """Stop the notifications and the waker thread, then destroy the subscription."""
        if self._subscription is None:
            return
        subscription, self._subscription = self._subscription, None
        with subscription:
            self._rcl.rcl_subscription_set_on_new_message_callback(
                subscription.pointer, _NO_CALLBACK, None)
        os.eventfd_write(self._wakeup, 1)
        self._waker.join()
        os.close(self._wakeup)
        subscription.destroy_when_not_in_use()
        self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))
