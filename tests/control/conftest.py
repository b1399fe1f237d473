import pytest


@pytest.fixture(scope="session")
def physical_model():
    """The paper helicopter's 9-state model (eq. 19) at a 5 m hover, as MODEL.json content."""
    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    return linearize(p, trim(p, height=5.0)).reduce("paper9").to_model()
