"""The one "did you mean" helper (flexcapture_env.naming) and the messages built on it."""
import pytest

from flexcapture_env.naming import closest, did_you_mean, quote_with_hints


def test_did_you_mean_suggests_the_closest_choice():
    assert did_you_mean("residual_scal", ["action_mode", "residual_scale"]) == " (did you mean 'residual_scale'?)"
    assert closest("lerning_rate", ["learning_rate", "gamma"]) == "learning_rate"


@pytest.mark.parametrize("name", ["zzzzzz", 3, None])
def test_no_suggestion_for_far_or_non_string_names(name):
    assert did_you_mean(name, ["action_mode", "residual_scale"]) == ""
    assert closest(name, ["action_mode", "residual_scale"]) is None


def test_quote_with_hints_lists_each_name():
    assert quote_with_hints(["lerning_rate", "zzz"], ["learning_rate", "gamma"]) == \
        "'lerning_rate' (did you mean 'learning_rate'?), 'zzz'"


def test_every_layer_uses_the_same_wording():
    from agents.hyperparams import build_spec, check_algo
    from agents.train import check_env_id
    from flexcapture_env.config import ConfigError, load_config
    from flexcapture_env.envs.capture_env import EnvOptions

    messages = []
    for call in (lambda: check_algo("sca"), lambda: check_env_id("FlexCapture-v9"),
                 lambda: build_spec("sac", {"lerning_rate": 0.1}),
                 lambda: EnvOptions.from_kwargs({"residual_scal": 0.1}),
                 lambda: load_config({**load_config("three_link").to_dict(), "controller": {}})):
        with pytest.raises((ValueError, TypeError, ConfigError)) as err:
            call()
        messages.append(str(err.value))
    expected = ("'sac'", "'FlexCapture-v0'", "'learning_rate'", "'residual_scale'", "'control'")
    for msg, name in zip(messages, expected):
        assert f" (did you mean {name}?)" in msg, msg
