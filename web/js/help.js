// The keyboard shortcuts: one table drives both the key handling and the help overlay, so they cannot drift.

export const SHORTCUTS = [
  { keys: ['←', '→', '↑', '↓'], text: 'rotate the view', camera: true },
  { keys: ['Shift + arrows'], text: 'pan', camera: true },
  { keys: ['+', '−'], text: 'zoom in / out', camera: true },
  { keys: ['R'], text: 'reset the view' },
  { keys: ['1', '2'], text: 'view from +X / −X', anatomical: 'anterior / posterior view' },
  { keys: ['3', '4'], text: 'view from +Y / −Y', anatomical: "view from the patient's left / right" },
  { keys: ['5', '6'], text: 'view from +Z (top) / −Z (bottom)', anatomical: 'superior / inferior view (anterior up)' },
  { keys: ['A'], text: 'switch turntable / free (arcball) rotation' },
  { keys: ['M'], text: 'measure: click two points' },
  { keys: ['C'], text: 'copy a link to this view' },
  { keys: ['S'], text: 'save the frame' },
  { keys: ['?'], text: 'this help' },
];
const MOUSE = [
  ['Left drag / one finger', 'rotate'],
  ['Right drag, Shift + drag / two fingers', 'pan'],
  ['Wheel / pinch', 'zoom'],
  ['Click / tap', 'pick the surface point: position and value'],
  ['Drag a plane handle / Alt + drag', 'move a clip plane / the last one'],
];

export class HelpDialog {
  constructor(dialog) {
    this.dialog = dialog;
    this.setAnatomical(false);
  }

  /** Patient scans: the view keys are anatomical views. */
  setAnatomical(anatomical) {
    const rows = SHORTCUTS.map((s) => [s.keys.map((k) => `<kbd>${k}</kbd>`).join(' '), (anatomical && s.anatomical) || s.text])
      .concat(MOUSE);
    this.dialog.querySelector('tbody').innerHTML = rows.map(([a, b]) => `<tr><td>${a}</td><td>${b}</td></tr>`).join('');
  }

  toggle() {
    if (this.dialog.open) this.dialog.close();
    else this.dialog.showModal();
  }
}

/** Routes key presses to actions unless the user is typing into a field (where the keys mean text). */
export function installShortcuts(actions) {
  addEventListener('keydown', (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const t = e.target;
    // Keys typed into a text field, or used by a select or slider to change its value, stay theirs.
    const textField = t instanceof HTMLTextAreaElement || (t instanceof HTMLInputElement && !['range', 'color', 'checkbox', 'button'].includes(t.type));
    if (textField || (t instanceof HTMLSelectElement && e.key !== '?')) return;
    if ((t instanceof HTMLInputElement && t.type === 'range') && e.key.startsWith('Arrow')) return;
    if (document.querySelector('dialog[open]') && e.key !== '?') return;
    const step = 0.08;
    const map = {
      ArrowLeft: () => (e.shiftKey ? actions.pan(-30, 0) : actions.orbit(step, 0)),
      ArrowRight: () => (e.shiftKey ? actions.pan(30, 0) : actions.orbit(-step, 0)),
      ArrowUp: () => (e.shiftKey ? actions.pan(0, -30) : actions.orbit(0, step)),
      ArrowDown: () => (e.shiftKey ? actions.pan(0, 30) : actions.orbit(0, -step)),
      '+': () => actions.zoom(0.9), '=': () => actions.zoom(0.9), '-': () => actions.zoom(1.1), _: () => actions.zoom(1.1),
      r: actions.reset,
      // The view buttons' slots: +X … −Z, or Anterior … Inferior for a patient scan.
      1: () => actions.axis(0), 2: () => actions.axis(1), 3: () => actions.axis(2),
      4: () => actions.axis(3), 5: () => actions.axis(4), 6: () => actions.axis(5),
      a: actions.toggleOrbit, c: actions.copyLink, s: actions.saveFrame, m: actions.measure, '?': actions.help,
    };
    const run = map[e.key] || map[e.key.toLowerCase()]; // R, A, C, S, M as r, a, c, s, m
    if (!run) return;
    e.preventDefault();
    run();
  });
}
