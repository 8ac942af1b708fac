"""Shared fixtures for the experiment tests: the smoke protocol as a SessionSpec, the
loopback-only LSL settings, SDL virtual joysticks."""

import pytest

from experiment.protocol_adapter import load_spec


@pytest.fixture(scope="session")
def smoke_spec():
    """protocols/smoke.toml: 2 conditions, 32 s runs, loose training rule."""
    return load_spec("smoke")


@pytest.fixture(scope="session")
def bentinck_spec():
    return load_spec("bentinck2020")


#: liblsl settings that keep every LSL socket of a test on this machine: no IPv6, resolve
#: queries only to 127.0.0.1, multicast listening only on loopback (liblsl's lsl_api.cfg
#: keys; docs/experiment.md).  liblsl reads the file once per process, at its first use,
#: so it is set before any test touches pylsl; control processes inherit it.
LSL_LOOPBACK_CFG = """\
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
ListenAddress = 127.0.0.1
AddressesOverride = {127.0.0.1}
[lab]
KnownPeers = {127.0.0.1}
"""


@pytest.fixture(scope="session")
def lsl_loopback(tmp_path_factory):
    """``LSLAPICFG`` pointing at :data:`LSL_LOOPBACK_CFG` for the whole test process."""
    import os

    path = tmp_path_factory.mktemp("lsl") / "lsl_api.cfg"
    path.write_text(LSL_LOOPBACK_CFG)
    old = os.environ.get("LSLAPICFG")
    os.environ["LSLAPICFG"] = str(path)
    yield path
    if old is None:
        os.environ.pop("LSLAPICFG", None)
    else:
        os.environ["LSLAPICFG"] = old


@pytest.fixture
def sdl():
    """Plugs SDL virtual joysticks (2 axes) in: ``sdl()`` attaches one and returns it;
    every one still attached is unplugged at the end."""
    import pygame

    from experiment.inputs import prepare_sdl_environment
    from experiment.virtual_joystick import VirtualJoystick

    prepare_sdl_environment(headless=True)
    pygame.display.init()
    pygame.joystick.init()
    attached = []

    def attach():
        vj = VirtualJoystick.attach(n_axes=2)
        attached.append(vj)
        return vj

    yield attach
    for vj in attached:
        vj.detach()
    pygame.event.clear()
