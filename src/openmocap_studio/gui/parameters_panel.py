"""The parameters dock: every field of each stage's params dataclass, edited live.

The form is built from ``dataclasses.fields`` of ``core.stage_params(stage)`` (so
a new algorithm's parameters appear without GUI code), rebuilt when the core
switches the stage, and every edit calls ``core.update_params(stage, field=value)``;
a value the stage rejects (InputError) is shown and the field goes back.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import TYPE_CHECKING, Any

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
    QPushButton,
    QScrollArea,
    QSlider,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import STAGES, default_core, safe_disconnect
from openmocap_studio.pipeline.param_fields import (
    AUTO,
    allows_auto,
    field_docs,
    field_types,
    value_kind,
)

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

#: The spin-box value that stands for "auto" in a field that may be chosen automatically.
AUTO_VALUE = -1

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


def _field_types(params: Any) -> dict[str, Any]:
    return field_types(params)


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
        if getattr(params, "automatic", None) is not None:
            self._add_auto_rows()
        self._layout.addRow(self.error_label)

    def _add_auto_rows(self) -> None:
        """What the automatic settings chose, per camera, and a button to choose again."""
        self.auto_label = QLabel()
        self.auto_label.setObjectName("autoSummary")
        self.auto_label.setWordWrap(True)
        self.auto_label.setStyleSheet("color: #555")
        again = QPushButton("Choose again")
        again.setObjectName("retuneButton")
        again.setToolTip("Choose the automatic settings again from the cameras' next frames")
        again.clicked.connect(self._retune)
        self._layout.addRow(again)
        self._layout.addRow(self.auto_label)
        self.refresh_auto()

    def refresh_auto(self) -> None:
        """Show what the automatic settings chose (the window calls this with its
        diagnostics refresh: live cameras settle over their first frames)."""
        label = getattr(self, "auto_label", None)
        if label is None or (not self.isVisible() and label.text()):
            return
        summaries = getattr(self._core, "detector_summaries", dict)()
        try:
            automatic = getattr(self._core.stage_params(self.stage), "automatic", False)
        except (KeyError, LookupError, AttributeError, InputError):
            automatic = False
        if not automatic:
            text = "Every setting given: nothing is chosen automatically."
        elif summaries:
            text = "\n".join(f"{cid}: {line}" for cid, line in sorted(summaries.items()))
        else:
            text = "Automatic: chosen from each camera's frames when it runs."
        if text != label.text():
            label.setText(text)

    def _retune(self) -> None:
        retune = getattr(self._core, "retune_detectors", None)
        if retune is not None:
            retune()
        self.refresh_auto()

    # --------------------------------------------------------------- editors
    def _make_editor(self, name: str, kind: Any, value: Any) -> QWidget | None:
        if allows_auto(kind) and value_kind(kind) in (int, float):
            return self._auto_editor(name, value_kind(kind), value)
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
            return self._with_slider(name, spin, int(lo), int(hi)) if name in SLIDERS else spin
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

    def _auto_editor(self, name: str, kind: type, value: Any) -> QWidget:
        """A spin box whose lowest value reads "auto" (the detector chooses it)."""
        _, hi, decimals = KNOWN_RANGES.get(name, (0, 1e6, 3))
        spin: QSpinBox | QDoubleSpinBox
        if kind is int:
            spin = QSpinBox()
            spin.setRange(AUTO_VALUE, int(hi))
        else:
            spin = QDoubleSpinBox()
            spin.setDecimals(int(decimals) or 3)
            spin.setRange(AUTO_VALUE, hi)
        spin.setSpecialValueText(AUTO)
        spin.setKeyboardTracking(False)
        spin.setValue(AUTO_VALUE if value == AUTO else value)
        spin.setProperty("auto_field", True)

        def edited(v: float, n: str = name) -> None:
            self._edit(n, AUTO if v <= AUTO_VALUE else kind(v))

        spin.valueChanged.connect(edited)
        self.editors[name] = spin
        if name not in SLIDERS or kind is not int:
            return spin
        return self._with_slider(name, spin, AUTO_VALUE, int(hi))

    @staticmethod
    def _with_slider(name: str, spin: QSpinBox, lo: int, hi: int) -> QWidget:
        """``spin`` with a slider beside it over ``lo .. hi`` (kept in step both ways)."""
        slider = QSlider(Qt.Orientation.Horizontal)
        slider.setObjectName(f"{name}_slider")
        slider.setRange(lo, hi)
        slider.setValue(spin.value())
        slider.valueChanged.connect(spin.setValue)
        spin.valueChanged.connect(slider.setValue)
        row = QWidget()
        lay = QHBoxLayout(row)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(slider, 1)
        lay.addWidget(spin)
        return row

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
        self.refresh_auto()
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
                    auto = editor.property("auto_field") and value == AUTO
                    editor.setValue(AUTO_VALUE if auto else value)
                    slider = self.findChild(QSlider, f"{name}_slider")
                    if slider is not None:
                        slider.blockSignals(True)
                        slider.setValue(int(editor.value()))
                        slider.blockSignals(False)
            finally:
                editor.blockSignals(False)


class ParametersPanel(QDockWidget):
    """Dock with one form per stage (detector, tracker, reconstruction)."""

    edited = Signal(str)

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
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

    def refresh_auto(self) -> None:
        """Show what each camera's automatic detector settings are now."""
        for form in self.forms.values():
            form.refresh_auto()

    def editor(self, stage: str, field: str) -> QWidget:
        """The editor of ``stage``'s parameter ``field`` (a spin box, combo or check box)."""
        return self.forms[stage].editors[field]
