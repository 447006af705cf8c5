// The few Node APIs the unit tests use (node:test, node:assert), declared here so that the
// tests need no @types/node. Node 18 and newer have all of them.

declare module 'node:test' {
  export function test(name: string, fn: () => void | Promise<void>): Promise<void>;
}

declare module 'node:assert' {
  interface StrictAssert {
    ok(value: unknown, message?: string): asserts value;
    equal<T>(actual: unknown, expected: T, message?: string): asserts actual is T;
    notEqual(actual: unknown, expected: unknown, message?: string): void;
    deepEqual<T>(actual: unknown, expected: T, message?: string): asserts actual is T;
    throws(fn: () => unknown, expected?: RegExp, message?: string): void;
  }
  export const strict: StrictAssert;
}
