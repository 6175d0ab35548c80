"""The forecast settings, validated as you type; Enter (or leaving the field) applies a valid value."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Input, Label, Static

from geoloc_studio.app.messages import SettingsEdited
from geoloc_studio.app.widgets import css_beside
from geoloc_studio.app.widgets.rows import Rows

if TYPE_CHECKING:
    from geoloc_studio.project import ForecastSettings

FIELD_HELP = {
    "sample_spacing_m": "metres between route samples",
    "antenna_height_m": "antenna height above ground, m",
    "azimuth_step_deg": "horizon ray spacing, deg (divides 360)",
    "max_distance_m": "horizon ray length, m",
    "elevation_cutoff_deg": "satellites below this are ignored, deg",
    "start_utc": "time window start (ISO 8601, UTC)",
    "end_utc": "time window end (ISO 8601, UTC)",
    "step_s": "seconds between epochs",
    "constellations": "comma-separated: gps, galileo, glonass, beidou, qzss",
    "min_satellites": "usable satellites needed for a fix",
    "max_pdop": "largest PDOP that still counts as a fix",
    "clock_model": "per_constellation (a clock per system) or single",
    "availability_threshold": "share of epochs with a fix for GNSS mode",
    "min_segment_length_m": "shorter denied stretches are dropped, m",
    "merge_gap_m": "segments closer than this are merged, m",
    "margin_m": "safety margin added at both ends, m",
}


def parse_value(field: str, text: str):
    """Text -> a value for the project model to validate (it coerces numbers and ISO times)."""
    text = text.strip()
    if field == "constellations":
        return [c.strip().lower() for c in text.split(",") if c.strip()]
    if field in ("start_utc", "end_utc"):
        return text.replace("Z", "+00:00") if text.endswith("Z") else text
    return text


# Pydantic's error types, said the way a surveyor typing into the field needs to hear them.
_ERROR_TEXT = {
    "float_parsing": "not a number: type digits, e.g. 1.5",
    "float_type": "not a number: type digits, e.g. 1.5",
    "int_parsing": "not a whole number: type digits, e.g. 4",
    "int_from_float": "must be a whole number, e.g. 4",
    "int_type": "not a whole number: type digits, e.g. 4",
    "datetime_parsing": "not a time: use ISO 8601 in UTC, e.g. 2022-02-04T06:00:00Z",
    "datetime_from_date_parsing": "not a time: use ISO 8601 in UTC, e.g. 2022-02-04T06:00:00Z",
    "datetime_type": "not a time: use ISO 8601 in UTC, e.g. 2022-02-04T06:00:00Z",
    "missing": "needs a value",
}


def error_text(err: dict) -> str:
    """One readable sentence for a validation error (``project/schema.py``: pydantic's error types);
    our validators' own messages are kept."""
    if err["type"] in _ERROR_TEXT:
        return _ERROR_TEXT[err["type"]]
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] in ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "literal_error", "enum"):
        return msg.replace("Input should be", "must be")
    return msg


def validate_field(settings: ForecastSettings, field: str, text: str) -> tuple[ForecastSettings | None, str]:
    """The settings with ``field`` set from ``text``, or None and the reason it is invalid."""
    from geoloc_studio.project import ForecastSettings
    from geoloc_studio.project.schema import ValidationError

    data = settings.model_dump()
    data[field] = parse_value(field, text)
    if not text.strip():
        return None, "needs a value"
    try:
        return ForecastSettings.model_validate(data), ""
    except ValidationError as exc:
        return None, error_text(exc.errors()[0])


def preview_table(values: list[tuple[str, str]]) -> Rows:
    """The form's rows (``forecast.start_screen.settings_rows``) as text, laid out as the fields will be (see :class:`SettingsForm`)."""
    rows = []
    for name, value in values:
        rows.append((name, Text(f" {value}")))
        rows.append(("", Text(FIELD_HELP.get(name, ""), style="dim")))
    return Rows(rows, gap=0, label_width=24, label_style="dim")


class SettingsForm(VerticalScroll):
    """Escape in a field puts back the value in use and leaves the field (the tab's keys work again).

    Until :meth:`build_fields` the values are one text laid out as the fields (its 17 inputs and
    their 48 labels and rows were half the cost of the first screen): the app builds the fields
    in the frame after the first full screen.
    """

    DEFAULT_CSS = css_beside(__file__)
    BINDINGS = [Binding("escape", "leave_field", "Leave the field", show=False)]

    def __init__(self, *, id: str | None = None):
        super().__init__(id=id)
        self.settings: ForecastSettings | None = None
        # Made by build_fields: the field names come from the project model, which loads later.
        self.fields: dict[str, Input] = {}
        self.messages: dict[str, Label] = {}
        self.preview = Static("", id="settings-preview")
        self.fields_built = False

    def compose(self) -> ComposeResult:
        yield Static("Forecast settings  [dim](Enter applies; undo with ctrl+z)[/]", classes="form-title")
        if not self.fields_built:
            yield self.preview
            return
        for name in self.fields:
            with Horizontal(classes="field-row"):
                yield Label(name, classes="field-name")
                yield self.fields[name]
            yield self.messages[name]

    async def build_fields(self) -> None:
        """Mount the input fields in place of the text (once)."""
        if self.fields_built:
            return
        from geoloc_studio.forecast.start_screen import field_names

        self.fields_built = True
        names = field_names()
        self.fields = {name: Input(id=f"set-{name}", classes="field-input", select_on_focus=False) for name in names}
        self.messages = {name: Label(FIELD_HELP.get(name, ""), id=f"msg-{name}", classes="field-msg") for name in names}
        await self.recompose()
        if self.settings is not None:
            self.show(self.settings)

    def show_glance(self, values: list[tuple[str, str]]) -> None:
        """The values a fresh start shows (``forecast.start_screen.settings_rows``, kept) while it loads: text, not fields."""
        self.preview.update(preview_table(values))

    def show(self, settings: ForecastSettings) -> None:
        # (the project model has loaded: the forecast's numpy-free modules are cheap now)
        from geoloc_studio.forecast.start_screen import format_value, settings_rows

        self.settings = settings
        if not self.fields_built:
            self.preview.update(preview_table(settings_rows(settings)))
            return
        for name, inp in self.fields.items():
            text = format_value(getattr(settings, name))
            if inp.value != text:
                with inp.prevent(Input.Changed):
                    inp.value = text
            inp.remove_class("-invalid")
            self._message(name, "")

    def _message(self, name: str, error: str) -> None:
        msg = self.messages[name]
        msg.update(error or FIELD_HELP.get(name, ""))
        msg.set_class(bool(error), "-error")

    def _field(self, inp: Input) -> str:
        return (inp.id or "").removeprefix("set-")

    def on_input_changed(self, event: Input.Changed) -> None:
        event.stop()
        if self.settings is None:
            return
        name = self._field(event.input)
        _, error = validate_field(self.settings, name, event.value)
        event.input.set_class(bool(error), "-invalid")
        self._message(name, error)

    def _apply(self, inp: Input) -> None:
        if self.settings is None:
            return
        name = self._field(inp)
        new, _ = validate_field(self.settings, name, inp.value)
        if new is not None and new != self.settings:
            self.post_message(SettingsEdited(new, name))

    def action_leave_field(self) -> None:
        from geoloc_studio.forecast.start_screen import format_value

        focused = self.screen.focused
        if isinstance(focused, Input) and self.settings is not None:
            name = self._field(focused)
            with focused.prevent(Input.Changed):
                focused.value = format_value(getattr(self.settings, name))
            focused.remove_class("-invalid")
            self._message(name, "")
            self.screen.set_focus(None)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._apply(event.input)

    def on_input_blurred(self, event: Input.Blurred) -> None:
        event.stop()
        self._apply(event.input)
