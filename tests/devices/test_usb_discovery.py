"""USB discovery lists the devices a profile could use, and nothing else."""

from types import SimpleNamespace

from hardware.drivers.usb_discovery import classify, list_usb_devices


def device(vendor, product, device_class=0):
    return SimpleNamespace(
        idVendor=vendor, idProduct=product, bDeviceClass=device_class, iSerialNumber=0, bus=1,
        address=4,
    )  # fmt: skip


def test_known_controllers_and_cameras_are_listed():
    found = list_usb_devices(
        lambda: [
            device(0x0403, 0xFAF0),
            device(0x2676, 0xBA02),
            device(0x1313, 0x8078),  # a PM100D power meter
            device(0x1313, 0x8089),  # a Thorlabs camera
            device(0x046D, 0xC52B),
            device(0x1234, 0x5678, 0x0E),
        ]  # fmt: skip
    )
    assert [(d.vendor, d.kind) for d in found] == [
        ("Thorlabs APT (FTDI)", "stage-controller"),
        ("Basler", "camera"),
        ("Thorlabs PM100D", "radiometer"),
        ("Thorlabs", "camera"),
        ("UVC", "camera"),
    ]
    assert found[0].as_dict()["vendor_id"] == "0403"
    assert found[0].as_dict()["product_id"] == "faf0"


def test_nothing_connected_is_an_empty_list():
    assert list_usb_devices(lambda: []) == []
    assert list_usb_devices() == []  # this machine: no devices (or no libusb), no error
    assert classify(0x0403, 0x6001, 0) == ("FTDI", "serial")
