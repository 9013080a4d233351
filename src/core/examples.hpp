#pragma once
// The paper's two simulation examples as named closed loops (Section 4; docs/theory.md §11).

#include "core/closed_loop.hpp"

namespace trackbound {

// Example 1: plant (37) ẋ = a σ(x) + b u, backlash-like hysteresis, x_d = 12.5 sin 2.3t; P = 5.
ClosedLoopConfig Example1();
// Example 2: plant (39), dead zone, x_d = 2.5 sin t; P = (41).
ClosedLoopConfig Example2();
// 1 or 2; throws InvalidInput otherwise.
ClosedLoopConfig ExampleByNumber(int number);

}  // namespace trackbound
