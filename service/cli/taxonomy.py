"""`ceci taxonomy report`: how the raw mapping covers HM3D, per class and sub-category."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from model.data.hm3d import HM3DFormatError
from model.data.mapping_coverage import format_report, taxonomy_report
from model.paths import data_dir, hm3d_zip
from model.taxonomy.raw_mapping import RawMappingError, load_raw_mapping
from model.taxonomy.taxonomy import TaxonomyError, load_taxonomy

REPORT_EXAMPLE = "Example: ceci taxonomy report --data ../shared/data --top 20"


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `taxonomy report`."""
    parser = subparsers.add_parser(
        "taxonomy",
        help="inspect the taxonomy and raw-category mapping against HM3D",
        description="Inspect the taxonomy and the raw-category mapping against HM3D.",
        epilog=REPORT_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = parser.add_subparsers(dest="taxonomy_command", required=True, metavar="ACTION")
    report = actions.add_parser(
        "report",
        help="count HM3D instances per class and sub-category, and ground-truth coverage",
        description=(
            "Resolve every object instance of HM3DSem-v0.2.zip through the raw mapping and "
            "print instances mapped, dropped and unknown; instances per class; and, for the "
            "affordance categories, instances per sub-category and how many carry ground truth."
        ),
        epilog=REPORT_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    report.add_argument(
        "--data",
        type=Path,
        default=None,
        metavar="DIR",
        help="data root holding hm3dsem/HM3DSem-v0.2.zip; default: $CECI_DATA_DIR, "
        "else ../shared/data",
    )
    report.add_argument(
        "--mapping", type=Path, default=None, metavar="TSV", help="default: the packaged one"
    )
    report.add_argument(
        "--taxonomy", type=Path, default=None, metavar="TOML", help="default: the packaged one"
    )
    report.add_argument(
        "--top",
        type=int,
        default=10,
        metavar="N",
        help="sub-categories listed per category class; 0 lists all (default: 10)",
    )
    report.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    """Print the report; 2 when no HM3D zip is found, 1 on a malformed input file."""
    root = data_dir(args.data)
    zip_path = hm3d_zip(root) if root is not None else None
    if zip_path is None or not zip_path.is_file():
        where = f" (looked for {zip_path})" if zip_path is not None else ""
        print(
            f"error: no HM3D data{where}: pass --data DIR or set CECI_DATA_DIR "
            "(expected DIR/hm3dsem/HM3DSem-v0.2.zip)",
            file=sys.stderr,
        )
        return 2
    try:
        tax = load_taxonomy(args.taxonomy)
        mapping = load_raw_mapping(args.mapping, tax)
        report = taxonomy_report(zip_path, mapping, tax)
    except (TaxonomyError, RawMappingError, HM3DFormatError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_report(report, top=args.top or None), end="")
    return 0
