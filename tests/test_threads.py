import re

import pytest
import torch

from pda.threads import ENVIRONMENT, SMALL_WORK, thread_count, threads_for


@pytest.fixture(autouse=True)
def _two_threads(monkeypatch):
    """Each test starts from 2 threads and no override; the count is put back afterwards."""
    monkeypatch.delenv(ENVIRONMENT, raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_small_work_runs_on_one_thread_and_the_count_comes_back():
    with threads_for(SMALL_WORK - 1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2


def test_large_work_leaves_the_count_alone():
    with threads_for(SMALL_WORK):
        assert torch.get_num_threads() == 2
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize(
    ("rows", "expected"), [(0, 1), (1, 1), (SMALL_WORK - 1, 1), (SMALL_WORK, None), (10 * SMALL_WORK, None)]
)
def test_the_decision_below_and_above_the_threshold(rows, expected):
    assert thread_count(rows) == expected


def test_the_count_comes_back_after_an_exception():
    with pytest.raises(RuntimeError, match="inside"), threads_for(1):
        assert torch.get_num_threads() == 1
        raise RuntimeError("inside")
    assert torch.get_num_threads() == 2


def test_a_count_the_block_changed_is_restored_too():
    with threads_for(SMALL_WORK):
        torch.set_num_threads(1)
    assert torch.get_num_threads() == 2


def test_blocks_nest():
    with threads_for(1):
        with threads_for(SMALL_WORK):  # leaves the outer block's count alone
            assert torch.get_num_threads() == 1
        with threads_for(1):
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with threads_for(SMALL_WORK):
        with threads_for(1):
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize("value", ["", "auto", " AUTO "])
def test_auto_override_is_the_measured_rule(monkeypatch, value):
    monkeypatch.setenv(ENVIRONMENT, value)
    assert thread_count(1) == 1
    assert thread_count(SMALL_WORK) is None


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_override_sets_the_count_whatever_the_size(monkeypatch, threads):
    monkeypatch.setenv(ENVIRONMENT, str(threads))
    for rows in (1, SMALL_WORK):
        assert thread_count(rows) == threads
        with threads_for(rows):
            assert torch.get_num_threads() == threads
        assert torch.get_num_threads() == 2


@pytest.mark.parametrize("value", ["off", " OFF "])
def test_off_never_changes_the_count(monkeypatch, value):
    monkeypatch.setenv(ENVIRONMENT, value)
    for rows in (1, SMALL_WORK):
        assert thread_count(rows) is None
        with threads_for(rows):
            assert torch.get_num_threads() == 2


@pytest.mark.parametrize("value", ["0", "-1", "+2", "two", "1.5", "2 threads", "²", "none"])
def test_bad_override_values_raise_a_clear_error(monkeypatch, value):
    monkeypatch.setenv(ENVIRONMENT, value)
    message = (
        f"{ENVIRONMENT} must be 'auto' \\(or unset\\), 'off' or a positive integer .*; got {re.escape(repr(value))}"
    )
    with pytest.raises(ValueError, match=message):
        with threads_for(1):
            pass  # pragma: no cover
    assert torch.get_num_threads() == 2


def test_bad_sizes_raise():
    with pytest.raises(ValueError, match="rows must be >= 0"):
        thread_count(-1)
    with pytest.raises(TypeError):
        thread_count(1.5)  # type: ignore[arg-type]
    assert thread_count(torch.tensor(3)) == 1  # a tensor's integer (e.g. a shape's entry) is fine
