"""The runner's shielded stop: a stop signal waits for it, then is honoured (no nodes)."""
import os
import signal

import pytest

from furuta_bringup.runner import _shielded


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_during_the_stop_lets_it_finish_then_interrupts(sig):
    before = signal.getsignal(sig)
    finished = []
    with pytest.raises(KeyboardInterrupt):
        with _shielded():
            os.kill(os.getpid(), sig)
            finished.append(True)          # the stop was not cut short
    assert finished == [True]
    assert signal.getsignal(sig) == before


def test_a_quiet_stop_raises_nothing():
    with _shielded():
        pass


def test_an_ignored_signal_stays_ignored():
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with _shielded():
            os.kill(os.getpid(), signal.SIGHUP)
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
