"""ServiceResponder: a reply lost to a client not yet matched is counted, not warned about on the node's terminal."""

import contextlib
import warnings

import pytest

from skyhook_common.ros import ServiceResponder


class FakeService:
    """One pending request; send_response warns as rclpy does when the client's reader is not matched."""

    class srv_type:  # noqa: N801 - the attribute rclpy services have
        Request = Response = dict

    def __init__(self, warning: str):
        self.handle = contextlib.nullcontext()
        self.handle.service_take_request = self._take
        self._pending = [({}, 'header')]
        self._warning = warning
        self.sent = 0

    def _take(self, _request_type):
        return self._pending.pop() if self._pending else (None, None)

    def callback(self, request, response):
        return response

    def send_response(self, response, header):
        self.sent += 1
        warnings.warn(self._warning, RuntimeWarning, stacklevel=1)


class FakeNode:
    def __init__(self, service):
        self.services = [service]


def test_a_reply_the_client_cannot_receive_yet_is_counted_not_warned():
    service = FakeService('failed to send response (timeout): client will not receive response')
    responder = ServiceResponder(FakeNode(service))
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert responder.serve() == 1
    assert service.sent == 1 and responder.undelivered == 1


def test_any_other_warning_still_reaches_the_terminal():
    responder = ServiceResponder(FakeNode(FakeService('something else went wrong')))
    with pytest.warns(RuntimeWarning, match='something else'):
        responder.serve()
    assert responder.undelivered == 0
