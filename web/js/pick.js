// Click-to-pick: turns a click on the canvas into a pick in request pixels and shows what the ray hit.

export class PickPanel {
  constructor(element) {
    this.element = element;
    this.last = null;
  }

  /** Click position (CSS px in a box of boxWidth × boxHeight) → pixel of the request that is on screen. */
  static requestPixel(x, y, boxWidth, boxHeight, request) {
    const px = Math.floor((x / boxWidth) * request.width);
    const py = Math.floor((y / boxHeight) * request.height);
    return { x: Math.max(0, Math.min(request.width - 1, px)), y: Math.max(0, Math.min(request.height - 1, py)) };
  }

  pending() {
    this.element.hidden = false;
    this.element.textContent = 'picking…';
  }

  /** extra: more lines (the ruler's); unit: of length, for curvature (1/unit); second: the second dataset's listing. */
  show(answer, isoCount, extra = [], unit = '', second) {
    this.last = answer;
    this.element.hidden = false;
    const f = (v, digits = 2) => v.map((x) => x.toFixed(digits)).join(', ');
    const per = unit && ` 1/${unit}`, k = (name, v, u) => (v == null ? [] : [`${name}${Number(v.toPrecision(4))}${u}`]);
    const text = [...(answer.hit
      ? [
          answer.cap ? 'cap       (the cut)' : `surface   ${answer.surface + 1}${isoCount > 1 ? ` of ${isoCount}` : ''}`,
          `value     ${Number(answer.value.toPrecision(6))}`,
          ...k(`${second?.name}: `.padEnd(10), answer.second_value, second?.unit ? ` ${second.unit}` : ''),
          `world     ${f(answer.world)}`,
          `voxel     ${f(answer.voxel)}`,
          `normal    ${f(answer.normal)}`,
          ...k('mean κ    ', answer.mean_curvature, per),
          ...k('Gauss K   ', answer.gaussian_curvature, per && per + '²'),
          `depth     ${answer.depth.toFixed(2)}`,
          `level     ${answer.level}`,
        ]
      : ['no surface under the pointer']), ...extra].join('\n');
    const body = document.createElement('div');
    body.textContent = text;
    const close = document.createElement('button');
    close.type = 'button';
    close.textContent = 'Close';
    close.setAttribute('aria-label', 'Close the picked point panel');
    close.addEventListener('click', () => { this.element.hidden = true; });
    this.element.replaceChildren(body, close);
  }
}
