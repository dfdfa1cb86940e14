// The paper's fallback without a webcam: the pointer steers the eye.
//
// Mapping (docs/viewer.md, "Page"): over the view area (the element the proof sits in), the
// pointer's position relative to the area's centre, as a fraction of its half width / half height,
// times POINTER_RANGE_MM gives the eye's x (right +) and y (up +); z stays at the scene's default
// eye distance. The area's centre is the centred viewer; its left and right edges are ±300 mm, a
// head moved a shoulder's width to either side at arm's length. A mouse steers while it hovers;
// touch and pen steer while they are down (drag).

export const POINTER_RANGE_MM = 300;

export function eyeFromPointer(clientX, clientY, rect, zMm) {
  const clamp = (v) => Math.max(-1, Math.min(1, v));
  const fx = clamp((2 * (clientX - rect.left)) / rect.width - 1);
  const fy = clamp(1 - (2 * (clientY - rect.top)) / rect.height);
  return [fx * POINTER_RANGE_MM, fy * POINTER_RANGE_MM, zMm];
}

/**
 * Steer with pointer events over `area`; calls onEye([x, y, z]) for each move. Returns a function
 * that removes the listeners.
 */
export function steerWithPointer(area, zMm, onEye) {
  const move = (event) => {
    if (event.pointerType !== 'mouse' && event.buttons === 0 && event.type === 'pointermove') return;
    onEye(eyeFromPointer(event.clientX, event.clientY, area.getBoundingClientRect(), zMm));
  };
  area.addEventListener('pointermove', move);
  area.addEventListener('pointerdown', move);
  return () => {
    area.removeEventListener('pointermove', move);
    area.removeEventListener('pointerdown', move);
  };
}

/** A synthetic pointer move at fractions (fx, fy) of `area` (test switch `pointer=`): dispatched
 *  on the element under that point, so it reaches the listener above exactly as a mouse would. */
export function dispatchPointerAt(area, fx, fy) {
  const rect = area.getBoundingClientRect();
  const clientX = rect.left + fx * rect.width;
  const clientY = rect.top + fy * rect.height;
  const target = document.elementFromPoint(clientX, clientY) ?? area;
  target.dispatchEvent(new PointerEvent('pointermove', {
    bubbles: true, cancelable: true, composed: true, pointerType: 'mouse', isPrimary: true,
    pointerId: 1, clientX, clientY, buttons: 0,
  }));
}
