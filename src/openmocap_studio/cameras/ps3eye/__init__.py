"""The PS3 Eye (USB 1415:2000) over pyusb: see driver.py, stream.py, registers.py."""

from openmocap_studio.cameras.ps3eye.driver import (
    OV534,
    UDEV_RULE,
    PS3EyeCamera,
    PS3EyeInfo,
    find_ps3eyes,
    list_ps3eyes,
    supported_rates,
)

__all__ = [
    "OV534",
    "UDEV_RULE",
    "PS3EyeCamera",
    "PS3EyeInfo",
    "find_ps3eyes",
    "list_ps3eyes",
    "supported_rates",
]
