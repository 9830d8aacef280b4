"""Every `pxr.UsdValidation` validator, wrapped as a rule (id = the validator's name).

So one run gives Pixar's checks and ours in one report. usd-core 26.x has no
`UsdUtils.ComplianceChecker` and no `usdchecker` binary (engine-rules.md §0.1-0.2); the
registry's validators are run here the way usdchecker's selector does (§1.2), all at once
through one `ValidationContext` per asset.
"""

from __future__ import annotations

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import _RULES, USD_FORMATS, Rule, register

PREFIX = ""  # rule id == validator name, e.g. "usdSkelValidators:SkelBindingApiValidator"
# validators that read referenced files themselves: not run while external refs are blocked
READS_DEPENDENCIES = {
    "usdUtilsValidators:MissingReferenceValidator",
    "usdUtilsValidators:PackageEncapsulationValidator",
}
USDZ_ONLY = {
    "usdUtilsValidators:PackageEncapsulationValidator",
    "usdUtilsValidators:FileExtensionValidator",
    "usdUtilsValidators:RootPackageValidator",
    "usdUtilsValidators:UsdzPackageValidator",
}


class PixarRule(Rule):
    """A wrapped UsdValidation validator; findings come from one shared context run."""

    source = "pxr.UsdValidation"
    validator_name: str = ""

    def check(self, ctx, params):
        if self.validator_name in READS_DEPENDENCIES and ctx.blocked_externals:
            ctx.skip_reason = "external references are blocked (see package.external_refs)"
            return
        yield from pixar_errors(ctx).get(self.validator_name, [])

    @property
    def fixable(self) -> bool:
        """Pixar's own fixers (e.g. MaterialBindingApiAppliedValidator applies the API)."""
        from pxr import UsdValidation

        v = UsdValidation.ValidationRegistry().GetOrLoadValidatorByName(self.validator_name)
        return bool(v and v.GetFixers())

    def fix(self, stage, params) -> int:
        from pxr import Usd, UsdValidation

        reg = UsdValidation.ValidationRegistry()
        ctx = UsdValidation.ValidationContext(reg.GetOrLoadValidatorsByName([self.validator_name]))
        target, n = stage.GetEditTarget(), 0
        for err in ctx.Validate(stage):
            for fixer in err.GetValidator().GetFixers() if err.GetValidator() else []:
                if fixer.CanApplyFix(err, target, Usd.TimeCode.Default()):
                    n += int(bool(fixer.ApplyFix(err, target, Usd.TimeCode.Default())))
        return n


def _severity(err) -> Severity:
    from pxr import UsdValidation

    t = err.GetType()
    if t == UsdValidation.ValidationErrorType.Error:
        return Severity.ERROR
    if t == UsdValidation.ValidationErrorType.Warn:
        return Severity.WARNING
    return Severity.INFO


def _site_path(err) -> str | None:
    for s in err.GetSites():
        if s.IsPrim():
            return str(s.GetPrim().GetPath())
        if s.IsProperty():
            return str(s.GetProperty().GetPath())
    return None


def pixar_errors(ctx) -> dict[str, list[Finding]]:
    """Run the selected UsdValidation validators once on ctx.stage; findings by validator."""
    cached = getattr(ctx, "_pixar", None)
    if cached is not None:
        return cached
    from pxr import UsdValidation

    names = sorted(getattr(ctx, "pixar_selected", None) or all_validator_names())
    if ctx.blocked_externals:
        names = [n for n in names if n not in READS_DEPENDENCIES]
    if ctx.format != "usdz":
        names = [n for n in names if n not in USDZ_ONLY]
    out: dict[str, list[Finding]] = {}
    if names and ctx.stage is not None:
        reg = UsdValidation.ValidationRegistry()
        vctx = UsdValidation.ValidationContext(reg.GetOrLoadValidatorsByName(names))
        for err in vctx.Validate(ctx.stage):
            validator = err.GetValidator()
            name = str(validator.GetMetadata().name) if validator else "unknown"
            msg = " ".join(err.GetMessage().split())
            if name == "usdValidation:CompositionErrorTest" and "was muted" in msg:
                continue  # we muted it: package.external_refs reports the cause
            out.setdefault(name, []).append(
                Finding(
                    msg,
                    prim=_site_path(err),
                    code=str(err.GetName()) or None,
                    severity=_severity(err),
                )
            )
    ctx._pixar = out
    return out


def all_validator_names() -> list[str]:
    from pxr import UsdValidation

    reg = UsdValidation.ValidationRegistry()
    return sorted(str(m.name) for m in reg.GetAllValidatorMetadata() if not m.isSuite)


def _register_all() -> None:
    from pxr import UsdValidation

    reg = UsdValidation.ValidationRegistry()
    for meta in sorted(reg.GetAllValidatorMetadata(), key=lambda m: str(m.name)):
        if meta.isSuite:
            continue
        name = str(meta.name)
        if name in _RULES:
            continue
        doc = " ".join(str(meta.doc).split())
        keywords = ", ".join(str(k) for k in meta.GetKeywords())
        cls = type(
            "Pixar_" + name.replace(":", "_"),
            (PixarRule,),
            {
                "id": PREFIX + name,
                "validator_name": name,
                "summary": doc.split(". ")[0].rstrip(".") + ".",
                "doc": f"{doc}\n\nOpenUSD validator `{name}` (keywords: {keywords}), run "
                f"through pxr.UsdValidation. Source: engine-rules.md §1.1, P1b.",
                "hint": doc.split(". ")[0].rstrip(".") + ".",
                "formats": frozenset({"usdz"}) if name in USDZ_ONLY else USD_FORMATS,
                "severity": Severity.ERROR,
            },
        )
        register(cls)


_register_all()
