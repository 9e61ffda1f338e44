"""API views: DRF viewsets on a router; they parse the request, call a selector or a service
and serialize. Permissions: ``EngineerReadAdminWrite`` (settings' default)."""

from __future__ import annotations

from django.core.exceptions import ValidationError as DjangoValidationError
from django.shortcuts import get_object_or_404
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, extend_schema, extend_schema_view
from rest_framework import mixins, status, viewsets
from rest_framework.decorators import action
from rest_framework.exceptions import ValidationError
from rest_framework.response import Response

from risk.analyses import selectors as analysis_selectors
from risk.analyses import services as analysis_services
from risk.analyses.models import Scenario
from risk.api import serializers
from risk.api.authentication import ChallengeMixin
from risk.qra import selectors as qra_selectors
from risk.sites import services as site_services
from risk.sites.models import Fence, Site, SourceArea, TrailSection

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}

CONFIGURATION_PARAMETERS = [
    OpenApiParameter(
        "fragmentation",
        OpenApiTypes.BOOL,
        description="1: fragmental rockfalls (default), 0: unfragmented",
    ),
    OpenApiParameter(
        "fences", OpenApiTypes.BOOL, description="1: with the fences, 0: natural state (default)"
    ),
]


def flag(request, name: str, default: bool) -> bool:
    raw = request.query_params.get(name)
    if raw is None or raw == "":
        return default
    if raw.lower() in _TRUE:
        return True
    if raw.lower() in _FALSE:
        return False
    raise ValidationError({name: f"{name} must be 0 or 1, got {raw!r}."})


def integer(request, name: str) -> int | None:
    raw = request.query_params.get(name)
    if raw in (None, ""):
        return None
    try:
        return int(raw)
    except ValueError:
        raise ValidationError({name: f"{name} must be an integer id, got {raw!r}."}) from None


def feature_collection(serializer_class, queryset):
    return Response(serializer_class(queryset, many=True).data)


@extend_schema_view(
    list=extend_schema(summary="Sites, each with its last analysis and its progress"),
    retrieve=extend_schema(summary="A site, with bounds_wgs84 [[s, w], [n, e]]"),
)
class SiteViewSet(ChallengeMixin, viewsets.ReadOnlyModelViewSet):
    """Sites. Created from a DEM by admins (the admin or ``manage.py site_import``)."""

    queryset = Site.objects.all()
    serializer_class = serializers.SiteSerializer

    def get_serializer_class(self):
        if self.action == "retrieve":
            return serializers.SiteDetailSerializer
        return serializers.SiteSerializer

    def list(self, request, *args, **kwargs):
        return Response(self.get_serializer(analysis_selectors.site_list(), many=True).data)

    def retrieve(self, request, *args, **kwargs):
        site = analysis_selectors.site_detail(site=self.get_object())
        return Response(self.get_serializer(site).data)

    @extend_schema(
        summary="Trail sections (GeoJSON, EPSG:4326)",
        responses=serializers.TrailSectionSerializer(many=True),
    )
    @action(detail=True)
    def sections(self, request, pk=None):
        site = self.get_object()
        return feature_collection(
            serializers.TrailSectionSerializer, site.trail_sections.order_by("name", "id")
        )

    @extend_schema(
        summary="Fences (GeoJSON, EPSG:4326)", responses=serializers.FenceSerializer(many=True)
    )
    @action(detail=True)
    def fences(self, request, pk=None):
        site = self.get_object()
        return feature_collection(serializers.FenceSerializer, site.fences.order_by("name", "id"))

    @extend_schema(
        summary="Source areas (GeoJSON, EPSG:4326)",
        responses=serializers.SourceAreaSerializer(many=True),
    )
    @action(detail=True)
    def sources(self, request, pk=None):
        site = self.get_object()
        return feature_collection(
            serializers.SourceAreaSerializer, site.source_areas.order_by("name", "id")
        )

    @extend_schema(
        summary="Analyses of the site, newest first, with progress",
        responses=serializers.AnalysisSerializer(many=True),
    )
    @action(detail=True)
    def analyses(self, request, pk=None):
        site = self.get_object()
        queryset = analysis_selectors.analyses_with_progress(
            site.analyses.order_by("-created", "-id")
        )
        return Response(serializers.AnalysisSerializer(queryset, many=True).data)

    @extend_schema(
        summary="Scenarios of the latest analysis (or ?analysis=id), with progress",
        parameters=[OpenApiParameter("analysis", OpenApiTypes.INT)],
        responses=serializers.ScenarioSerializer(many=True),
    )
    @action(detail=True)
    def scenarios(self, request, pk=None):
        site = self.get_object()
        analysis_id = integer(request, "analysis")
        analysis = get_object_or_404(site.analyses, pk=analysis_id) if analysis_id else None
        queryset = analysis_selectors.scenarios_of(site=site, analysis=analysis)
        return Response(serializers.ScenarioSerializer(queryset, many=True).data)

    @extend_schema(
        summary="Start an analysis (admins): every volume class x fragmentation x fences",
        request=None,
        responses={202: serializers.AnalysisStartedSerializer},
    )
    @action(detail=True, methods=["post"])
    def analyse(self, request, pk=None):
        site = self.get_object()
        try:
            analysis = analysis_services.analysis_start(site=site, user=request.user)
        except DjangoValidationError as exc:
            raise serializers.django_errors(exc) from exc
        scenarios = analysis.scenarios.count()
        chunks = sum(s.chunks_total for s in analysis.scenarios.all())
        body = {
            "analysis_id": analysis.pk,
            "status": analysis.status,
            "scenarios": scenarios,
            "chunks": chunks,
        }
        return Response(body, status=status.HTTP_202_ACCEPTED)

    @extend_schema(
        summary="QRA of every trail section in one configuration (table 5.4)",
        parameters=CONFIGURATION_PARAMETERS,
        responses=OpenApiTypes.OBJECT,
    )
    @action(detail=True)
    def qra(self, request, pk=None):
        site = self.get_object()
        return Response(
            qra_selectors.site_qra(
                site=site,
                fragmentation=flag(request, "fragmentation", True),
                fences=flag(request, "fences", False),
            )
        )

    @extend_schema(
        summary="Risk reduction bought by the fences, per section and in total",
        parameters=CONFIGURATION_PARAMETERS[:1],
        responses=OpenApiTypes.OBJECT,
    )
    @action(detail=True, url_path="fence-reduction")
    def fence_reduction(self, request, pk=None):
        site = self.get_object()
        return Response(
            qra_selectors.fence_reduction(
                site=site, fragmentation=flag(request, "fragmentation", True)
            )
        )

    @extend_schema(
        summary="A sample of simulated trajectories (GeoJSON lines, EPSG:4326)",
        parameters=CONFIGURATION_PARAMETERS + [OpenApiParameter("volume_class", OpenApiTypes.INT)],
        responses={200: OpenApiTypes.OBJECT},
    )
    @action(detail=True)
    def trajectories(self, request, pk=None):
        site = self.get_object()
        return Response(
            analysis_selectors.trajectories_feature_collection(
                site=site,
                fragmentation=flag(request, "fragmentation", True),
                fences=flag(request, "fences", False),
                volume_class=integer(request, "volume_class"),
            )
        )

    @extend_schema(
        summary="Deposits of the latest analysis (GeoJSON points, EPSG:4326)",
        parameters=CONFIGURATION_PARAMETERS + [OpenApiParameter("volume_class", OpenApiTypes.INT)],
        responses=serializers.DepositSerializer(many=True),
    )
    @action(detail=True)
    def deposits(self, request, pk=None):
        site = self.get_object()
        return Response(
            analysis_selectors.deposits_feature_collection(
                site=site,
                fragmentation=flag(request, "fragmentation", True),
                fences=flag(request, "fences", False),
                volume_class=integer(request, "volume_class"),
            )
        )


class _SiteFeatureViewSet(ChallengeMixin, viewsets.ModelViewSet):
    """Features of sites as GeoJSON; ``?site=id`` filters; writes (admins) via the services."""

    filter_site = True

    def get_queryset(self):
        queryset = self.model.objects.order_by("site", "name", "id")
        if self.action == "list":
            site_id = integer(self.request, "site")
            if site_id is not None:
                queryset = queryset.filter(site_id=site_id)
        return queryset

    def perform_destroy(self, instance):
        site_services.site_feature_delete(instance=instance)


SITE_FILTER = extend_schema_view(
    list=extend_schema(parameters=[OpenApiParameter("site", OpenApiTypes.INT)])
)


@SITE_FILTER
class TrailSectionViewSet(_SiteFeatureViewSet):
    model = TrailSection
    serializer_class = serializers.TrailSectionSerializer

    @extend_schema(
        summary="QRA of one section in the four configurations (or those of "
        "?fragmentation=&fences=), with the fences' risk reduction and F-N curves",
        parameters=[
            OpenApiParameter(
                "fragmentation",
                OpenApiTypes.BOOL,
                description="1 or 0: only the fragmental or unfragmented configurations "
                "(omitted: both)",
            ),
            OpenApiParameter(
                "fences",
                OpenApiTypes.BOOL,
                description="1 or 0: only the configurations with or without the fences "
                "(omitted: both)",
            ),
        ],
        responses=OpenApiTypes.OBJECT,
    )
    @action(detail=True)
    def qra(self, request, pk=None):
        fragmentation = flag(request, "fragmentation", None)  # omitted: both settings
        fences = flag(request, "fences", None)
        section = get_object_or_404(TrailSection.objects.select_related("site"), pk=pk)
        return Response(
            qra_selectors.section_qra(section=section, fragmentation=fragmentation, fences=fences)
        )

    @extend_schema(
        summary="The section's stored risk over time (before / after each re-run), each with "
        "the versions of its inputs; optional ?fragmentation=&fences= filter",
        parameters=CONFIGURATION_PARAMETERS,
        responses=OpenApiTypes.OBJECT,
    )
    @action(detail=True, url_path="risk-history")
    def risk_history(self, request, pk=None):
        section = get_object_or_404(TrailSection, pk=pk)
        fragmentation = flag(request, "fragmentation", None)  # omitted: every configuration
        fences = flag(request, "fences", None)
        return Response(
            {
                "section_id": section.pk,
                "unit": "annual probability of loss of life (1/yr)",
                "history": qra_selectors.section_risk_history(
                    section=section, fragmentation=fragmentation, fences=fences
                ),
            }
        )


@SITE_FILTER
class FenceViewSet(_SiteFeatureViewSet):
    model = Fence
    serializer_class = serializers.FenceSerializer


@SITE_FILTER
class SourceAreaViewSet(_SiteFeatureViewSet):
    model = SourceArea
    serializer_class = serializers.SourceAreaSerializer


class AnalysisViewSet(ChallengeMixin, viewsets.ReadOnlyModelViewSet):
    """Analyses with their progress (chunks done / total)."""

    serializer_class = serializers.AnalysisSerializer

    def get_queryset(self):
        return analysis_selectors.analyses_with_progress().order_by("-created", "-id")


@extend_schema_view(list=extend_schema(parameters=[OpenApiParameter("analysis", OpenApiTypes.INT)]))
class ScenarioViewSet(
    ChallengeMixin, mixins.ListModelMixin, mixins.RetrieveModelMixin, viewsets.GenericViewSet
):
    """Scenarios with their progress; ``?analysis=id`` filters."""

    serializer_class = serializers.ScenarioSerializer

    def get_queryset(self):
        queryset = Scenario.objects.select_related("volume_class").order_by(
            "analysis", "volume_class__order", "fragmentation", "fences"
        )
        analysis_id = integer(self.request, "analysis")
        if analysis_id is not None:
            queryset = queryset.filter(analysis_id=analysis_id)
        return queryset
