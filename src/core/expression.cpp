#include "core/expression.hpp"

#include <charconv>
#include <cstdio>
#include <numbers>
#include <optional>

namespace trackbound {

ExpressionError::ExpressionError(int column, const std::string& reason)
    : InvalidInput("column " + std::to_string(column) + ": " + reason), column_(column), reason_(reason) {}

namespace {

using Op = Expression::Op;

// The tree the parser builds: children by index into Parser::nodes_.
struct Node {
  Op op = Op::kConst;
  int a = -1, b = -1;  // operands (a only for one-argument operations)
  int index = 0;
  double value = 0.0;
  int column = 1;
  bool constant = true;  // no state, time or named constant below
};

struct Function {
  const char* name;
  Op op;
  int arity;
};
constexpr Function kFunctions[] = {
    {"sin", Op::kSin, 1},   {"cos", Op::kCos, 1},       {"tan", Op::kTan, 1},
    {"exp", Op::kExp, 1},   {"log", Op::kLog, 1},       {"sqrt", Op::kSqrt, 1},
    {"abs", Op::kAbs, 1},   {"tanh", Op::kTanh, 1},     {"sigmoid", Op::kSigmoid, 1},
    {"sign", Op::kSign, 1}, {"pow", Op::kPow, 2},       {"min", Op::kMin, 2},
    {"max", Op::kMax, 2},
};

const char* Symbol(Op op) {
  switch (op) {
    case Op::kAdd: return "+";
    case Op::kSub: return "-";
    case Op::kMul: return "*";
    case Op::kDiv: return "/";
    case Op::kPow: case Op::kPowInt: return "^";
    default: break;
  }
  for (const Function& f : kFunctions) {
    if (f.op == op) return f.name;
  }
  return "?";
}

double Apply(Op op, double a, double b) {
  using namespace expression_ops;
  switch (op) {
    case Op::kNeg: return -a;
    case Op::kAdd: return a + b;
    case Op::kSub: return a - b;
    case Op::kMul: return a * b;
    case Op::kDiv: return a / b;
    case Op::kPow: return pow_of(a, b);
    case Op::kSin: return sin_of(a);
    case Op::kCos: return cos_of(a);
    case Op::kTan: return std::tan(a);
    case Op::kExp: return std::exp(a);
    case Op::kLog: return std::log(a);
    case Op::kSqrt: return std::sqrt(a);
    case Op::kAbs: return std::abs(a);
    case Op::kTanh: return tanh_of(a);
    case Op::kSigmoid: return sigmoid_of(a);
    case Op::kSign: return sign_of(a);
    case Op::kMin: return b < a ? b : a;
    case Op::kMax: return b > a ? b : a;
    default: return a;
  }
}

bool IsIdentifierStart(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }
bool IsIdentifierChar(char c) { return IsIdentifierStart(c) || (c >= '0' && c <= '9'); }
bool IsDigit(char c) { return c >= '0' && c <= '9'; }

class Parser {
 public:
  Parser(std::string_view text, const ExpressionSymbols& symbols) : text_(text), symbols_(symbols) {}

  int ParseAll() {
    const int root = ParseSum();
    SkipSpace();
    if (pos_ < text_.size()) {
      Fail(Column(), text_[pos_] == ')' ? "unbalanced ')'" : "unexpected '" + std::string(1, text_[pos_]) + "'");
    }
    return root;
  }
  const std::vector<Node>& nodes() const { return nodes_; }

 private:
  [[noreturn]] void Fail(int column, const std::string& reason) { throw ExpressionError(column, reason); }
  int Column() const { return static_cast<int>(pos_) + 1; }
  void SkipSpace() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
  }
  bool Accept(char c) {
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }

  int Add(Node n) {
    if (static_cast<int>(nodes_.size()) >= kMaxExpressionNodes) {
      Fail(n.column, "expression too long: more than " + std::to_string(kMaxExpressionNodes) + " operations");
    }
    nodes_.push_back(n);
    return static_cast<int>(nodes_.size()) - 1;
  }
  int Leaf(Op op, int column, int index = 0, double value = 0.0) {
    Node n;
    n.op = op;
    n.index = index;
    n.value = value;
    n.column = column;
    n.constant = op == Op::kConst;
    return Add(n);
  }
  // An operation; folded to a constant when its operands are (division by a constant zero is
  // refused: it can only be a mistake).
  int Operation(Op op, int column, int a, int b = -1) {
    const bool constant = nodes_[a].constant && (b < 0 || nodes_[b].constant);
    if (op == Op::kDiv && nodes_[b].constant && nodes_[b].value == 0.0) {
      Fail(nodes_[b].column, "division by a constant zero");
    }
    if (constant) {
      const double v = Apply(op, nodes_[a].value, b < 0 ? 0.0 : nodes_[b].value);
      if (!std::isfinite(v)) {
        Fail(column, std::string("the constant operation '") + Symbol(op) + "' is not finite here (" +
                         FormatValue(v) + ")");
      }
      Node n;
      n.op = Op::kConst;
      n.value = v;
      n.column = nodes_[a].column;
      return Add(n);
    }
    Node n;
    n.op = op;
    n.a = a;
    n.b = b;
    n.column = column;
    n.constant = false;
    // An integer constant exponent: repeated multiplication, defined for a negative base.
    if (op == Op::kPow && nodes_[b].constant) {
      const double p = nodes_[b].value;
      if (p == std::floor(p) && std::abs(p) <= 64.0) {
        n.op = Op::kPowInt;
        n.index = static_cast<int>(p);
        n.b = -1;
      }
    }
    return Add(n);
  }

  int ParseSum() {
    int left = ParseProduct();
    for (;;) {
      SkipSpace();
      const int column = Column();
      if (Accept('+')) {
        left = Operation(Op::kAdd, column, left, ParseProduct());
      } else if (Accept('-')) {
        left = Operation(Op::kSub, column, left, ParseProduct());
      } else {
        return left;
      }
    }
  }
  int ParseProduct() {
    int left = ParseUnary();
    for (;;) {
      SkipSpace();
      const int column = Column();
      if (Accept('*')) {
        left = Operation(Op::kMul, column, left, ParseUnary());
      } else if (Accept('/')) {
        left = Operation(Op::kDiv, column, left, ParseUnary());
      } else {
        return left;
      }
    }
  }
  // What a refusal of the nesting says: the limit, and what counts as a level.
  inline static const std::string kTooDeep =
      "expression nested too deeply: more than " + std::to_string(kMaxExpressionStack) +
      " levels of parentheses, function calls, signs and powers";
  // -x^2 is −(x²), as in mathematics.
  int ParseUnary() {
    SkipSpace();
    const int column = Column();
    if (++depth_ > kMaxExpressionStack) Fail(column, kTooDeep);
    int r;
    if (Accept('-')) {
      r = Operation(Op::kNeg, column, ParseUnary());
    } else if (Accept('+')) {
      r = ParseUnary();
    } else {
      r = ParsePower();
    }
    --depth_;
    return r;
  }
  // a^b^c is a^(b^c).
  int ParsePower() {
    const int base = ParsePrimary();
    SkipSpace();
    const int column = Column();
    if (Accept('^')) return Operation(Op::kPow, column, base, ParseUnary());
    return base;
  }
  int ParsePrimary() {
    SkipSpace();
    const int column = Column();
    if (pos_ >= text_.size()) Fail(column, pos_ == 0 ? "empty expression" : "expression ends where a value was expected");
    const char c = text_[pos_];
    if (c == '(') {
      ++pos_;
      if (++depth_ > kMaxExpressionStack) Fail(column, kTooDeep);
      const int inner = ParseSum();
      --depth_;
      if (!Accept(')')) Fail(Column(), "missing ')' for the '(' at column " + std::to_string(column));
      return inner;
    }
    if (IsDigit(c) || c == '.') return ParseNumber();
    if (IsIdentifierStart(c)) return ParseName();
    Fail(column, "unexpected '" + std::string(1, c) + "'");
  }
  int ParseNumber() {
    const int column = Column();
    const std::size_t start = pos_;
    while (pos_ < text_.size() && (IsDigit(text_[pos_]) || text_[pos_] == '.')) ++pos_;
    if (pos_ < text_.size() && (text_[pos_] == 'e' || text_[pos_] == 'E')) {
      std::size_t p = pos_ + 1;
      if (p < text_.size() && (text_[p] == '+' || text_[p] == '-')) ++p;
      if (p < text_.size() && IsDigit(text_[p])) {
        pos_ = p;
        while (pos_ < text_.size() && IsDigit(text_[pos_])) ++pos_;
      }
    }
    double v = 0.0;
    const char* first = text_.data() + start;
    const char* last = text_.data() + pos_;
    const auto r = std::from_chars(first, last, v);
    if (r.ec == std::errc::result_out_of_range) {
      Fail(column, "number out of range '" + std::string(first, last) + "'");
    }
    if (r.ec != std::errc() || r.ptr != last) {
      Fail(column, "malformed number '" + std::string(first, last) + "'");
    }
    if (!std::isfinite(v)) Fail(column, "number out of range '" + std::string(first, last) + "'");
    return Leaf(Op::kConst, column, 0, v);
  }
  int ParseName() {
    const int column = Column();
    const std::size_t start = pos_;
    while (pos_ < text_.size() && IsIdentifierChar(text_[pos_])) ++pos_;
    const std::string name(text_.substr(start, pos_ - start));
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == '(') {
      ++pos_;
      const Function* f = nullptr;
      for (const Function& g : kFunctions) {
        if (name == g.name) f = &g;
      }
      if (f == nullptr) Fail(column, "unknown function '" + name + "'" + Known());
      if (++depth_ > kMaxExpressionStack) Fail(column, kTooDeep);
      std::vector<int> args;
      SkipSpace();
      if (!(pos_ < text_.size() && text_[pos_] == ')')) {
        args.push_back(ParseSum());
        while (Accept(',')) args.push_back(ParseSum());
      }
      --depth_;
      if (!Accept(')')) Fail(Column(), "missing ')' for " + name + "( at column " + std::to_string(column));
      if (static_cast<int>(args.size()) != f->arity) {
        Fail(column, name + " takes " + std::to_string(f->arity) + (f->arity == 1 ? " argument" : " arguments") +
                         ", got " + std::to_string(args.size()));
      }
      return Operation(f->op, column, args[0], f->arity == 2 ? args[1] : -1);
    }
    if (name == "t") {
      if (!symbols_.time) Fail(column, "t is not allowed here");
      return Leaf(Op::kTime, column);
    }
    if (name == "pi") return Leaf(Op::kConst, column, 0, std::numbers::pi);
    if (name.size() >= 2 && name[0] == 'x' && IsDigit(name[1])) {
      int k = 0;
      const auto r = std::from_chars(name.data() + 1, name.data() + name.size(), k);
      if (r.ec == std::errc() && r.ptr == name.data() + name.size() && name[1] != '0') {
        if (k >= 1 && k <= symbols_.states) return Leaf(Op::kState, column, k - 1);
        Fail(column, "unknown symbol '" + name + "': " +
                         (symbols_.states == 0 ? std::string("no state is allowed here")
                                               : "the plant's states are x1..x" + std::to_string(symbols_.states)));
      }
    }
    for (std::size_t i = 0; i < symbols_.constants.size(); ++i) {
      if (symbols_.constants[i] == name) return Leaf(Op::kConstant, column, static_cast<int>(i));
    }
    for (const Function& g : kFunctions) {
      if (name == g.name) Fail(column, name + " is a function: write " + name + "(...)");
    }
    Fail(column, "unknown symbol '" + name + "'" + Known());
  }
  std::string Known() const {
    std::string s = " (known: ";
    if (symbols_.states > 0) s += "x1..x" + std::to_string(symbols_.states) + ", ";
    if (symbols_.time) s += "t, ";
    for (const std::string& c : symbols_.constants) s += c + ", ";
    s += "pi; ";
    for (std::size_t i = 0; i < std::size(kFunctions); ++i) {
      s += std::string(i == 0 ? "" : ", ") + kFunctions[i].name;
    }
    return s + ")";
  }

  std::string_view text_;
  const ExpressionSymbols& symbols_;
  std::size_t pos_ = 0;
  int depth_ = 0;
  std::vector<Node> nodes_;
};

// Postfix order of the tree under `root`; returns the largest stack depth it needs.
int Emit(const std::vector<Node>& nodes, int root, std::vector<Expression::Instruction>& out, int depth) {
  const Node& n = nodes[static_cast<std::size_t>(root)];
  int need = depth + 1;
  if (n.a >= 0) need = std::max(need, Emit(nodes, n.a, out, depth));
  if (n.b >= 0) need = std::max(need, Emit(nodes, n.b, out, depth + 1));
  Expression::Instruction in;
  in.op = n.op;
  in.index = n.index;
  in.value = n.value;
  out.push_back(in);
  return need;
}

}  // namespace

bool IsExpressionFunction(std::string_view name) {
  for (const Function& f : kFunctions) {
    if (name == f.name) return true;
  }
  return false;
}

Expression::Expression() : text_("0") {
  Instruction zero;
  program_.push_back(zero);
}

Expression Expression::Parse(std::string_view text, const ExpressionSymbols& symbols) {
  if (text.size() > kMaxExpressionLength) {
    throw ExpressionError(static_cast<int>(kMaxExpressionLength) + 1,
                          "expression longer than " + std::to_string(kMaxExpressionLength) + " characters");
  }
  for (std::size_t i = 0; i < text.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c >= 0x7f) {
      throw ExpressionError(static_cast<int>(i) + 1, "character not allowed in an expression (only printable ASCII)");
    }
  }
  Parser parser(text, symbols);
  const int root = parser.ParseAll();
  Expression e;
  e.program_.clear();
  const int need = Emit(parser.nodes(), root, e.program_, 0);
  if (need > kMaxExpressionStack) {
    throw ExpressionError(1, "expression nested too deeply (needs " + std::to_string(need) +
                                 " pending operands, at most " + std::to_string(kMaxExpressionStack) + ")");
  }
  e.text_ = std::string(text);
  e.constant_names_ = symbols.constants;
  for (const Instruction& in : e.program_) {
    e.uses_state_ = e.uses_state_ || in.op == Op::kState;
    e.uses_time_ = e.uses_time_ || in.op == Op::kTime;
    e.uses_constants_ = e.uses_constants_ || in.op == Op::kConstant;
  }
  return e;
}

bool EnclosedInParentheses(std::string_view s) {
  if (s.size() < 2 || s.front() != '(' || s.back() != ')') return false;
  int depth = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    depth += s[i] == '(' ? 1 : (s[i] == ')' ? -1 : 0);
    if (depth == 0 && i + 1 < s.size()) return false;  // the first '(' closes before the end
  }
  return true;
}

namespace {
// "(a + b)" → "a + b": a function's argument needs no second pair.
std::string StripOuter(const std::string& s) { return EnclosedInParentheses(s) ? s.substr(1, s.size() - 2) : s; }
}  // namespace

std::string Expression::Canonical() const {
  std::vector<std::string> stack;
  for (const Instruction& in : program_) {
    switch (in.op) {
      case Op::kConst: stack.push_back(FormatValue(in.value)); break;
      case Op::kState: stack.push_back("x" + std::to_string(in.index + 1)); break;
      case Op::kTime: stack.push_back("t"); break;
      case Op::kConstant:
        stack.push_back(static_cast<std::size_t>(in.index) < constant_names_.size()
                            ? constant_names_[static_cast<std::size_t>(in.index)]
                            : "c" + std::to_string(in.index));
        break;
      case Op::kNeg: stack.back() = "(-" + stack.back() + ")"; break;
      case Op::kPowInt: stack.back() = "(" + stack.back() + " ^ " + std::to_string(in.index) + ")"; break;
      case Op::kAdd: case Op::kSub: case Op::kMul: case Op::kDiv: case Op::kPow: {
        const std::string b = stack.back();
        stack.pop_back();
        stack.back() = "(" + stack.back() + " " + Symbol(in.op) + " " + b + ")";
        break;
      }
      case Op::kMin: case Op::kMax: {
        const std::string b = stack.back();
        stack.pop_back();
        stack.back() = std::string(Symbol(in.op)) + "(" + StripOuter(stack.back()) + ", " + StripOuter(b) + ")";
        break;
      }
      default: stack.back() = std::string(Symbol(in.op)) + "(" + StripOuter(stack.back()) + ")"; break;
    }
  }
  return stack.empty() ? "0" : stack.back();
}

}  // namespace trackbound
