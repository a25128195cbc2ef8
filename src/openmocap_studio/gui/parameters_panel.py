"""The parameters dock: every field of each stage's params dataclass, edited live.

The form is built from ``dataclasses.fields`` of ``core.stage_params(stage)`` (so
a new algorithm's parameters appear without GUI code), rebuilt when the core
switches the stage, and every edit calls ``core.update_params(stage, field=value)``;
a value the stage rejects (InputError) is shown and the field goes back.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDockWidget,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QScrollArea,
    QSlider,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import STAGES, default_core, safe_disconnect

#: (minimum, maximum, decimals or step) of fields with a known meaning, by name.
KNOWN_RANGES: dict[str, tuple[float, float, int]] = {
    "threshold": (0, 255, 0),
    "alpha": (0.01, 1.99, 3),
    "beta": (0.0, 3.99, 3),
    "search_radius": (0.1, 100.0, 2),
    "tolerance_px": (0.05, 100.0, 2),
    "min_area": (0.0, 1e6, 4),
    "max_area": (0.0, 1e6, 4),
    "pad_px": (0, 32, 0),
    "min_cameras": (2, 64, 0),
    "max_coast_frames": (0, 1000, 0),
}
#: Fields that get a slider beside their spin box.
SLIDERS = ("threshold",)
LABELS = {
    "threshold": "Threshold (0–255)",
    "min_area": "Min area",
    "max_area": "Max area",
    "alpha": "α (position gain)",
    "beta": "β (velocity gain)",
    "search_radius": "Search radius (% diag.)",
    "tolerance_px": "Tolerance (px)",
}


def field_docs(params: Any) -> dict[str, str]:
    """``{field: text}`` from the "Attributes:" sections of the params class and its
    bases (Google style: ``name: text`` with deeper-indented continuation lines;
    ``a, b: text`` documents both)."""
    docs: dict[str, str] = {}
    for cls in reversed(type(params).__mro__):
        section: int | None = None  # indent of the "Attributes:" line while inside it
        entry: int | None = None  # indent of the entries
        current: list[str] = []
        for line in (cls.__doc__ or "").splitlines():
            stripped = line.strip()
            depth = len(line) - len(line.lstrip())
            if stripped == "Attributes:":
                section, entry, current = depth, None, []
                continue
            if section is None or not stripped:
                continue
            if depth <= section:
                section = None  # the next section began
                continue
            head = re.match(r"^([\w, ]+):\s*(.*)$", stripped)
            if head and (entry is None or depth <= entry):
                entry = depth
                current = [n.strip() for n in head.group(1).split(",") if n.strip()]
                for name in current:
                    docs[name] = head.group(2).strip()
            elif current:
                for name in current:
                    docs[name] = f"{docs[name]} {stripped}".strip()
    return docs


def _field_types(params: Any) -> dict[str, Any]:
    try:
        return typing.get_type_hints(type(params))
    except (NameError, TypeError):
        return {f.name: f.type for f in dataclasses.fields(params)}


class StageForm(QGroupBox):
    """The form of one stage's parameters."""

    def __init__(self, stage: str, title: str, core: Any, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.stage = stage
        self._title = title
        self._core = core
        self.editors: dict[str, QWidget] = {}
        self._layout = QFormLayout(self)
        self._layout.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        self.rebuild()

    def rebuild(self) -> None:
        while self._layout.rowCount():
            self._layout.removeRow(0)
        self.editors = {}
        self.error_label = QLabel()
        self.error_label.setStyleSheet("color: #c62828")
        self.error_label.setWordWrap(True)
        self.error_label.hide()
        try:
            self.setTitle(f"{self._title}: {self._core.current_stage(self.stage)}")
            params = self._core.stage_params(self.stage)
        except (KeyError, LookupError, AttributeError, InputError):
            params = None  # no source yet
        if not dataclasses.is_dataclass(params):
            return
        types = _field_types(params)
        docs = field_docs(params)
        for f in dataclasses.fields(params):
            editor = self._make_editor(f.name, types.get(f.name), getattr(params, f.name))
            if editor is None:
                continue
            if f.name in docs:
                for widget in (editor, self.editors[f.name]):
                    widget.setToolTip(f"{f.name}: {docs[f.name]}")
            label = LABELS.get(f.name, f.name.replace("_", " ").capitalize())
            self._layout.addRow(label, editor)
        self._layout.addRow(self.error_label)

    # --------------------------------------------------------------- editors
    def _make_editor(self, name: str, kind: Any, value: Any) -> QWidget | None:
        choices = typing.get_args(kind) if typing.get_origin(kind) is typing.Literal else ()
        if choices:
            box = QComboBox()
            box.addItems([str(c) for c in choices])
            box.setCurrentText(str(value))
            box.currentTextChanged.connect(
                lambda text, n=name, c=choices: self._edit(n, next(x for x in c if str(x) == text))
            )
            self.editors[name] = box
            return box
        if isinstance(value, bool):
            check = QCheckBox()
            check.setChecked(value)
            check.toggled.connect(lambda on, n=name: self._edit(n, bool(on)))
            self.editors[name] = check
            return check
        if isinstance(value, int):
            lo, hi, _ = KNOWN_RANGES.get(name, (-(2**31), 2**31 - 1, 0))
            spin = QSpinBox()
            spin.setRange(int(lo), int(hi))
            spin.setValue(value)
            spin.setKeyboardTracking(False)
            spin.valueChanged.connect(lambda v, n=name: self._edit(n, int(v)))
            self.editors[name] = spin
            if name not in SLIDERS:
                return spin
            slider = QSlider(Qt.Orientation.Horizontal)
            slider.setObjectName(f"{name}_slider")
            slider.setRange(int(lo), int(hi))
            slider.setValue(value)
            slider.valueChanged.connect(spin.setValue)
            spin.valueChanged.connect(slider.setValue)
            row = QWidget()
            lay = QHBoxLayout(row)
            lay.setContentsMargins(0, 0, 0, 0)
            lay.addWidget(slider, 1)
            lay.addWidget(spin)
            return row
        if isinstance(value, float):
            lo, hi, decimals = KNOWN_RANGES.get(name, (-1e9, 1e9, 3))
            spin = QDoubleSpinBox()
            spin.setDecimals(int(decimals) or 3)
            spin.setRange(lo, hi)
            spin.setSingleStep(10 ** -(max(1, int(decimals) - 1)))
            spin.setValue(value)
            spin.setKeyboardTracking(False)
            spin.valueChanged.connect(lambda v, n=name: self._edit(n, float(v)))
            self.editors[name] = spin
            return spin
        if isinstance(value, str):
            box = QComboBox()
            box.setEditable(True)
            box.addItem(value)
            box.currentTextChanged.connect(lambda text, n=name: self._edit(n, text))
            self.editors[name] = box
            return box
        return None  # tuples, arrays, nested objects: not editable here

    def _edit(self, name: str, value: Any) -> None:
        try:
            self._core.update_params(self.stage, **{name: value})
        except InputError as exc:
            self.error_label.setText(str(exc))
            self.error_label.show()
            self.sync()
            return
        self.error_label.hide()

    def sync(self) -> None:
        """Show the stage's current values (without editing them back)."""
        try:
            params = self._core.stage_params(self.stage)
        except (KeyError, LookupError, AttributeError, InputError):
            return
        for name, editor in self.editors.items():
            value = getattr(params, name, None)
            if value is None:
                continue
            editor.blockSignals(True)
            try:
                if isinstance(editor, QComboBox):
                    editor.setCurrentText(str(value))
                elif isinstance(editor, QCheckBox):
                    editor.setChecked(bool(value))
                else:
                    editor.setValue(value)
                    slider = self.findChild(QSlider, f"{name}_slider")
                    if slider is not None:
                        slider.blockSignals(True)
                        slider.setValue(int(value))
                        slider.blockSignals(False)
            finally:
                editor.blockSignals(False)


class ParametersPanel(QDockWidget):
    """Dock with one form per stage (detector, tracker, reconstruction)."""

    edited = Signal(str)

    def __init__(self, parent: QWidget | None = None, core: Any = None) -> None:
        super().__init__("Parameters", parent)
        self.setObjectName("parametersDock")
        self._core = core if core is not None else default_core()
        body = QWidget()
        layout = QVBoxLayout(body)
        self.forms: dict[str, StageForm] = {}
        for stage, title in STAGES:
            form = StageForm(stage, title, self._core)
            self.forms[stage] = form
            layout.addWidget(form)
        layout.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidget(body)
        scroll.setWidgetResizable(True)
        self.setWidget(scroll)
        self._core.stageChanged.connect(self._on_stage_changed)
        self._core.paramsChanged.connect(self._on_params_changed)
        self._core.sourceChanged.connect(self._on_source_changed)
        self.destroyed.connect(self._disconnect)

    def _disconnect(self) -> None:
        safe_disconnect(self._core.stageChanged, self._on_stage_changed)
        safe_disconnect(self._core.paramsChanged, self._on_params_changed)
        safe_disconnect(self._core.sourceChanged, self._on_source_changed)

    def _on_stage_changed(self, stage: str, _name: str) -> None:
        if stage in self.forms:
            self.forms[stage].rebuild()

    def _on_params_changed(self, stage: str) -> None:
        if stage in self.forms:
            self.forms[stage].sync()
            self.edited.emit(stage)

    def _on_source_changed(self) -> None:
        for form in self.forms.values():
            form.rebuild()

    def editor(self, stage: str, field: str) -> QWidget:
        """The editor of ``stage``'s parameter ``field`` (a spin box, combo or check box)."""
        return self.forms[stage].editors[field]
