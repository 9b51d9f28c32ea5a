"""`ceci taxonomy report`: how the raw mapping covers HM3D, per class and sub-category."""

from __future__ import annotations

import argparse
from pathlib import Path

from model.data.hm3d import HM3DFormatError
from model.data.mapping_coverage import format_report, taxonomy_report
from model.paths import hm3d_zip
from model.taxonomy.raw_mapping import RawMappingError, load_raw_mapping
from model.taxonomy.taxonomy import TaxonomyError, load_taxonomy
from service.cli.common import (
    NON_NEGATIVE_INT,
    CliError,
    add_command,
    add_mapping,
    add_options,
    data_root,
    input_errors,
)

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
    report = add_command(
        actions,
        "report",
        help="count HM3D instances per class and sub-category, and ground-truth coverage",
        description="Resolve every HM3D object instance through the raw mapping; print the "
        "counts per class and sub-category, and how many carry ground truth.",
        examples=REPORT_EXAMPLE,
        func=run_report,
    )
    add = report.add_argument
    help_data = "HM3D data root (default: $CECI_DATA_DIR, else ../shared/data)"
    add("--data", type=Path, default=None, metavar="DIR", help=help_data)
    add_mapping(report)
    help_taxonomy = "the taxonomy (default: model/taxonomy/taxonomy.toml)"
    add("--taxonomy", type=Path, default=None, metavar="TOML", help=help_taxonomy)
    add_options(report, ("--top", NON_NEGATIVE_INT, 10, "N", "sub-categories per class; 0: all"))


def run_report(args: argparse.Namespace) -> int:
    zip_path = hm3d_zip(data_root(args.data))
    if not zip_path.is_file():
        raise CliError(
            f"no HM3D data (looked for {zip_path}): pass --data DIR or set CECI_DATA_DIR "
            "(expected DIR/hm3dsem/HM3DSem-v0.2.zip)"
        )
    with input_errors(TaxonomyError, RawMappingError, HM3DFormatError):
        tax = load_taxonomy(args.taxonomy)
        mapping = load_raw_mapping(args.mapping, tax)
        report = taxonomy_report(zip_path, mapping, tax)
    print(format_report(report, top=args.top or None), end="")
    return 0
