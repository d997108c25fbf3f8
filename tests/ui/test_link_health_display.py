"""The status bar's link health names what the link dropped."""
from appliance.api import LinkStatus
from ui.live import status_html


def test_status_bar_shows_foreign_and_implausible_datagrams():
    status = LinkStatus("CMD", "OK", "hold", True, 10, 0, 300.0, "ok", 0, "",
                        foreign_datagrams=80000, implausible_measurements=3)
    text = status_html(status, "nobody")
    assert "from another sender 80000" in text and "implausible 3" in text
