"""run's observer (probe 3, I6): one without callable started and step is BadInput before any work, and an
exception raised by the observer's own step propagates unchanged (it is not reported as the run's status "error")."""
import pytest

from drakevs.config import RunConfig
from drakevs.errors import BadInput


class _StartedOnly:
    def started(self, loop, context):
        pass


class _StepNotCallable(_StartedOnly):
    step = 3


@pytest.mark.parametrize("observer", [object(), _StartedOnly(), _StepNotCallable(), "observer", 3])
def test_run_refuses_an_observer_without_started_and_step(observer, monkeypatch):
    import drakevs.runner as runner
    monkeypatch.setattr(runner, "build_closed_loop", lambda *a: pytest.fail("work done before the check"))
    with pytest.raises(BadInput, match="observer"):
        runner.run("seed2", RunConfig(duration=0.1), observer=observer)


class UserError(Exception):
    pass


class _Raising(_StartedOnly):
    def __init__(self, error):
        self.error = error

    def step(self, context):
        raise self.error


@pytest.mark.parametrize("error", [RuntimeError("user boom"), UserError("user boom"), KeyError("boom")])
def test_an_exception_of_the_observer_propagates_unchanged(error):
    from drakevs.runner import run
    with pytest.raises(type(error)) as caught:
        run("seed2", RunConfig(duration=0.1), observer=_Raising(error))
    assert caught.value is error
