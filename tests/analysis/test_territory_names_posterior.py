"""A posterior inlet's sub-territories are never named after an anterior artery."""

from savo_gui.analysis.territories_anatomy import anatomical_name, is_posterior_inlet


def test_a_basilar_branch_is_never_aca_or_mca():
    front_midline = (5.0, 10.0, 20.0)  # ACA for an ICA's branch
    lateral = (45.0, -10.0, 10.0)  # MCA for an ICA's branch
    low = (5.0, -20.0, -20.0)
    assert anatomical_name(front_midline, "ICA-R") == "ACA-R"
    assert anatomical_name(lateral, "ICA-R") == "MCA-R"
    assert anatomical_name(front_midline, "BA") == "PCA-R"
    assert anatomical_name(lateral, "BA") == "PCA-R"
    assert anatomical_name(low, "VA-L").startswith("brainstem")
    assert anatomical_name(front_midline) == "ACA-R"  # no inlet named: the table alone
    assert is_posterior_inlet("basilar tip") and not is_posterior_inlet("ICA-L")
