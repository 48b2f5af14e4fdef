import pytest
import torch

from perceptlab.latency import fastpath as lf


@pytest.mark.parametrize("name", lf.TRAINING_CASES)
def test_training_cases_build_a_model_batch_and_loss(name, one_torch_thread):
    case = lf.training_case(name, quick=True)
    if case.loss_fn is None:  # feature extraction
        with torch.no_grad():
            out = case.model(case.batch)
        assert out.shape == (case.batch.shape[0], 4096)
    else:
        loss = case.loss_fn(case.model.train(), case.batch)
        assert loss.dim() == 0 and torch.isfinite(loss)
    with pytest.raises(ValueError, match="unknown training case"):
        lf.training_case("alexnet")


def test_parity_scores_every_variant_against_eager(one_torch_thread, tmp_path):
    from pathlib import Path

    from perceptlab.person.models import build_person_net

    stubs = Path(__file__).resolve().parents[1] / "data_stubs" / "person"
    from perceptlab.person.batches import stack_records
    from perceptlab.person.formats import load_all

    test = stack_records(load_all(stubs, "test"), (126, 48))
    torch.manual_seed(0)
    model = build_person_net("donet").eval()
    res = lf.parity(model, test, 0.5, variants=("channels_last", "int8_dynamic_linear", "fp8"))
    assert set(res["eager_fp32"]["metrics"]) == {"orientation_mae_deg", "posture_bacc", "person_f1"}
    # channels_last computes the same numbers: its parity check passes
    assert res["channels_last"]["parity"]["ok"]
    assert set(res["int8_dynamic_linear"]["parity"]["checks"]) == set(res["eager_fp32"]["metrics"])
    assert "unknown variant" in res["fp8"]["failed"]
