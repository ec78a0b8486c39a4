// Design parts for the synthetic test data (rust/synth): a machined block, a nozzle and an
// inlet channel, built with OCCT and checked with BRepCheck_Analyzer. See
// rust/occt/src/modeling.rs for the parameters.
#pragma once
#include "trycatch.h"  // must come first: the exception hook cxx picks up

#include "asbuilt_occt.h"

namespace asbuilt {

struct MachinedSpec;
struct NozzleSpec;
struct InletSpec;

std::unique_ptr<Shape> make_machined(const MachinedSpec &spec);
std::unique_ptr<Shape> make_nozzle(const NozzleSpec &spec);
std::unique_ptr<Shape> make_inlet(const InletSpec &spec);

}  // namespace asbuilt
