import { strict as assert } from 'node:assert';

/** assert |actual - expected| <= eps. */
export function near(actual: number, expected: number, eps: number, what = ''): void {
  assert.ok(Math.abs(actual - expected) <= eps, `${what ? `${what}: ` : ''}${actual} is not within ${eps} of ${expected}`);
}
