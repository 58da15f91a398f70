#include "Cli.h"

#include "core/Error.h"

#include <sstream>

namespace volcast::cli {

Args parse(const CommandSpec& spec, const std::vector<std::string>& argv) {
    Args args;
    auto find = [&](const std::string& name, char shortName) -> const OptionSpec* {
        for (const OptionSpec& o : spec.options)
            if ((!name.empty() && o.name == name) || (shortName && o.shortName == shortName))
                return &o;
        return nullptr;
    };
    for (size_t i = 0; i < argv.size(); ++i) {
        const std::string& a = argv[i];
        if (a == "--") {
            args.positional.insert(args.positional.end(), argv.begin() + long(i) + 1, argv.end());
            break;
        }
        const OptionSpec* o = nullptr;
        std::string value;
        bool inlineValue = false;
        if (a.rfind("--", 0) == 0) {
            std::string name = a.substr(2);
            if (auto eq = name.find('='); eq != std::string::npos) {
                value = name.substr(eq + 1);
                name = name.substr(0, eq);
                inlineValue = true;
            }
            o = find(name, 0);
            if (!o)
                fail(ErrorCategory::Usage, "volcast ", spec.name, ": unknown option --", name,
                     " (see 'volcast help ", spec.name, "')");
        } else if (a.size() == 2 && a[0] == '-' && a[1] != '-' && !std::isdigit(a[1])) {
            o = find("", a[1]);
            if (!o)
                fail(ErrorCategory::Usage, "volcast ", spec.name, ": unknown option ", a,
                     " (see 'volcast help ", spec.name, "')");
        } else {
            args.positional.push_back(a);
            continue;
        }
        if (o->valueName.empty()) {
            if (inlineValue)
                fail(ErrorCategory::Usage, "volcast ", spec.name, ": --", o->name,
                     " takes no value");
            args.set(o->name, "1");
        } else {
            if (!inlineValue) {
                if (i + 1 >= argv.size())
                    fail(ErrorCategory::Usage, "volcast ", spec.name, ": --", o->name,
                         " needs a value (", o->valueName, ")");
                value = argv[++i];
            }
            args.set(o->name, value);
        }
    }
    return args;
}

std::string helpText(const CommandSpec& spec) {
    std::ostringstream os;
    os << spec.summary << "\n\nusage: " << spec.usage << "\n";
    if (!spec.options.empty()) os << "\noptions:\n";
    for (const OptionSpec& o : spec.options) {
        std::string left = o.shortName ? std::string("-") + o.shortName + ", " : "    ";
        left += "--" + o.name + (o.valueName.empty() ? "" : " " + o.valueName);
        os << "  " << left;
        if (left.size() < 28) os << std::string(28 - left.size(), ' ');
        else os << "\n  " << std::string(28, ' ');
        os << o.help << "\n";
    }
    if (!spec.notes.empty()) os << "\n" << spec.notes;
    if (!spec.examples.empty()) os << "\nexamples:\n";
    for (const std::string& e : spec.examples) os << "  " << e << "\n";
    return os.str();
}

}  // namespace volcast::cli
